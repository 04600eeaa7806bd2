"""The declarative body-model definition (``data/cometh49.json``), parsed and checked.

The file is the single source of the model: segments (a tree of rigid bodies, each
entered through a chain of revolute DOFs), DOF axes and limits, landmarks (keypoints as
fixed offsets on segments) and the bones used for height estimation. Lengths are
fractions of stature; in the neutral pose every segment frame is aligned with the world
axes (x forward, y left, z up), so offsets are world-aligned there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ModelError

__all__ = ["BoneDef", "DofDef", "LandmarkDef", "ModelDefinition", "SegmentDef", "load_definition"]


@dataclass(frozen=True)
class DofDef:
    """One revolute DOF: unit ``axis`` in its segment frame, limits in rad and rad/s."""

    name: str
    segment: str
    axis: tuple[float, float, float]
    lower_rad: float
    upper_rad: float
    velocity_lower_radps: float
    velocity_upper_radps: float
    source: str


@dataclass(frozen=True)
class SegmentDef:
    """A rigid segment: joint ``origin`` (fraction of stature) in the parent segment frame."""

    name: str
    parent: str | None
    origin: tuple[float, float, float]
    dofs: tuple[str, ...]


@dataclass(frozen=True)
class LandmarkDef:
    """A keypoint fixed on ``segment`` at ``offset`` (fraction of stature)."""

    name: str
    segment: str
    offset: tuple[float, float, float]


@dataclass(frozen=True)
class BoneDef:
    """A measurable bone: landmark pairs whose distance is ``proportion`` x stature."""

    name: str
    proportion: float
    pairs: tuple[tuple[str, str], ...]
    segments: tuple[str, ...]


@dataclass(frozen=True)
class ModelDefinition:
    """The parsed model file. Segments are in topological order (parents first)."""

    name: str
    segments: tuple[SegmentDef, ...]
    dofs: tuple[DofDef, ...]
    landmarks: tuple[LandmarkDef, ...]
    bones: tuple[BoneDef, ...]
    root_velocity_linear_mps: float
    root_velocity_angular_radps: float
    sources: dict[str, str]

    def segment(self, name: str) -> SegmentDef:
        for s in self.segments:
            if s.name == name:
                return s
        raise ModelError(f"unknown segment {name!r}; segments: {', '.join(self.segment_names)}")

    @property
    def segment_names(self) -> list[str]:
        return [s.name for s in self.segments]

    @property
    def dof_names(self) -> list[str]:
        return [d.name for d in self.dofs]

    @property
    def landmark_names(self) -> list[str]:
        return [lm.name for lm in self.landmarks]

    def children(self, segment: str) -> list[SegmentDef]:
        return [s for s in self.segments if s.parent == segment]

    def landmarks_on(self, segment: str) -> list[LandmarkDef]:
        return [lm for lm in self.landmarks if lm.segment == segment]

    def neutral_positions(self) -> dict[str, NDArray[np.float64]]:
        """Landmark positions (fraction of stature) in the neutral pose, root at its origin."""
        seg_pos: dict[str, NDArray[np.float64]] = {}
        for s in self.segments:
            base = seg_pos[s.parent] if s.parent else np.zeros(3)
            seg_pos[s.name] = base + np.asarray(s.origin)
        return {lm.name: seg_pos[lm.segment] + np.asarray(lm.offset) for lm in self.landmarks}


def _vec3(v: Any, what: str) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise ModelError(f"{what}: expected [x, y, z], got {v!r}")
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def parse_definition(doc: dict[str, Any]) -> ModelDefinition:
    """Check a decoded model document and build a :class:`ModelDefinition`."""
    segments: list[SegmentDef] = []
    dofs: list[DofDef] = []
    known: set[str] = set()
    for s in doc["segments"]:
        parent = s["parent"]
        if parent is not None and parent not in known:
            raise ModelError(f"segment {s['name']!r}: parent {parent!r} must come before it")
        seg = SegmentDef(s["name"], parent, _vec3(s["origin"], s["name"]), tuple(s["dofs"]))
        segments.append(seg)
        known.add(seg.name)
        for d in seg.dofs:
            raw = doc["dofs"][d]
            axis = np.asarray(_vec3(raw["axis"], d))
            if not math.isclose(float(np.linalg.norm(axis)), 1.0, abs_tol=1e-9):
                raise ModelError(f"dof {d!r}: axis must be a unit vector")
            lo, hi = math.radians(raw["lower_deg"]), math.radians(raw["upper_deg"])
            vlo, vhi = float(raw["velocity_lower"]), float(raw["velocity_upper"])
            if not (lo < hi and vlo < 0 < vhi):
                raise ModelError(f"dof {d!r}: need lower < upper and velocity_lower < 0 < upper")
            dofs.append(DofDef(d, seg.name, _vec3(raw["axis"], d), lo, hi, vlo, vhi, raw["source"]))
    if segments[0].parent is not None or any(s.parent is None for s in segments[1:]):
        raise ModelError("the first segment, and only it, must be the root")
    landmarks = []
    for name, raw in doc["landmarks"].items():
        if raw["segment"] not in known:
            raise ModelError(f"landmark {name!r}: unknown segment {raw['segment']!r}")
        landmarks.append(LandmarkDef(name, raw["segment"], _vec3(raw["offset"], name)))
    names = {lm.name for lm in landmarks}
    bones = []
    for b in doc["bones"]:
        pairs = tuple((str(p[0]), str(p[1])) for p in b["pairs"])
        if any(a not in names or c not in names for a, c in pairs):
            raise ModelError(f"bone {b['name']!r} names an unknown landmark")
        bones.append(BoneDef(b["name"], float(b["proportion"]), pairs, tuple(b["segments"])))
    root = doc["root"]
    return ModelDefinition(
        name=doc["name"],
        segments=tuple(segments),
        dofs=tuple(dofs),
        landmarks=tuple(landmarks),
        bones=tuple(bones),
        root_velocity_linear_mps=float(root["velocity_linear_mps"]),
        root_velocity_angular_radps=float(root["velocity_angular_radps"]),
        sources=dict(doc["sources"]),
    )


@lru_cache(maxsize=8)
def load_definition(path: str | None = None) -> ModelDefinition:
    """Load a model file (default: the packaged ``cometh49.json``). Cached; immutable."""
    if path is None:
        text = resources.files("cometh.model").joinpath("data/cometh49.json").read_text()
    else:
        text = Path(path).read_text(encoding="utf-8")
    try:
        return parse_definition(json.loads(text))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"malformed model file {path or 'cometh49.json'}: {exc!r}") from None
