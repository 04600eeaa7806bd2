"""Motion-capture clips: a generic CSV loader and placing a clip in the room.

:func:`load_mocap_csv` reads any CSV with a time column (or a fixed rate) and one column
per joint coordinate named by a pattern, ``{joint}:{axis}`` by default (``RHip:X``,
``RHip:Y``, ...). Coordinates are converted to metres (``units``) and to the world's z-up
frame (``up_axis``: the clip axis that points up, a proper rotation is applied). Joint
names are mapped to cometh keypoint names through built-in aliases (Human3.6M-style
``RHip``/``LShoulder``/``Neck``/``Head``, spelled-out names such as ``right_hip``,
``RightHip`` or ``hip_right``) plus the caller's explicit ``joint_map``; joints left
unmapped are ignored. Missing values become NaN.

A :class:`MocapMotion` moves and rotates the *whole clip* rigidly (a rotation about the
vertical through the clip's mean pelvis position, then a translation): the performer's
own walking path is kept, placed where it fits in the room away from other clips
(:func:`place_clip`). A scene longer than the clip plays it forwards and backwards
(continuous, bones stay rigid); a longer clip starts at a random time.
"""

from __future__ import annotations

import csv
import hashlib
import logging
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError, choices
from cometh.sim.config import MotionConfig, SimConfig
from cometh.sim.motion import PoseSamples
from cometh.sim.people import PersonSpec

__all__ = [
    "ALIASES",
    "MocapClip",
    "MocapFormat",
    "MocapMotion",
    "Placement",
    "load_mocap_csv",
    "place_clip",
]

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]

_UNITS: Mapping[str, float] = MappingProxyType({"m": 1.0, "cm": 0.01, "mm": 0.001})
_UP: Mapping[str, tuple[tuple[float, ...], ...]] = MappingProxyType(
    {  # clip coordinates -> z-up world (proper rotations)
        "z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        "-z": ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
        "y": ((1, 0, 0), (0, 0, -1), (0, 1, 0)),
        "-y": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
        "x": ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
        "-x": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    }
)
_PARTS = (
    "shoulder",
    "elbow",
    "wrist",
    "hand",
    "hip",
    "knee",
    "ankle",
    "heel",
    "foot",
    "eye",
    "ear",
    "big_toe",
    "small_toe",
)
_CENTRAL: Mapping[str, str] = MappingProxyType(
    {
        "neck": "neck",
        "thorax": "neck",
        "head": "head",
        "headtop": "head_top",
        "headend": "head_top",
        "nose": "nose",
        "hip": "mid_hip",
        "hips": "mid_hip",
        "pelvis": "mid_hip",
        "root": "mid_hip",
        "midhip": "mid_hip",
        "spine": "spine",
    }
)


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _aliases() -> dict[str, str]:
    table = dict(_CENTRAL)
    for part in _PARTS:
        p = _norm(part)
        for side, short in (("left", "l"), ("right", "r")):
            ours = f"{side}_{part}"
            for alias in (short + p, side + p, p + short, p + side, ours):
                table[_norm(alias)] = ours
    table["rtoe"], table["ltoe"] = "right_foot", "left_foot"
    return table


ALIASES: Mapping[str, str] = MappingProxyType(_aliases())
"""Normalised clip joint name (lower case, letters and digits) -> cometh landmark name."""


@dataclass(frozen=True)
class MocapFormat:
    """How to read a clip file (see :class:`~cometh.sim.config.MotionConfig`)."""

    time_column: str = "time"
    rate_hz: float = 50.0
    units: str = "m"
    up_axis: str = "z"
    column_pattern: str = "{joint}:{axis}"
    joint_map: Mapping[str, str] | None = None
    floor: str = "keep"

    @classmethod
    def from_config(cls, m: MotionConfig) -> MocapFormat:
        pairs = {}
        for item in m.joint_map:
            joint, sep, ours = item.partition("=")
            if not sep or not joint or not ours:
                raise ConfigError(f"motion.joint_map: expected 'ClipJoint=keypoint', got {item!r}")
            pairs[joint.strip()] = ours.strip()
        return cls(m.time_column, m.rate_hz, m.units, m.up_axis, m.column_pattern, pairs, m.floor)


@dataclass(frozen=True)
class MocapClip:
    """A loaded clip, world frame (z up, metres).

    Attributes:
        times_s: (T,) increasing times starting at 0.
        names: (J,) cometh landmark names of the joints.
        positions_m: (T, J, 3); NaN where the file had no value.
        path: the file read; sha256: its content hash.
        stature_m: stature estimated from the head height.
    """

    times_s: FloatArray
    names: tuple[str, ...]
    positions_m: FloatArray
    path: str
    sha256: str
    stature_m: float

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    def pelvis(self) -> FloatArray:
        """(T, 3) pelvis centre: ``mid_hip`` or the mean of the hips."""
        if "mid_hip" in self.names:
            return self.positions_m[:, self.names.index("mid_hip")]
        i, j = self.names.index("left_hip"), self.names.index("right_hip")
        return 0.5 * (self.positions_m[:, i] + self.positions_m[:, j])


def _column_regex(pattern: str) -> re.Pattern[str]:
    if "{joint}" not in pattern or "{axis}" not in pattern:
        raise ConfigError(
            f"motion.column_pattern must contain {{joint}} and {{axis}}, got {pattern!r}"
        )
    rx = (
        re.escape(pattern)
        .replace(r"\{joint\}", "(?P<joint>.+?)")
        .replace(r"\{axis\}", "(?P<axis>[XYZxyz])")
    )
    return re.compile(f"^{rx}$")


def load_mocap_csv(path: str | Path, fmt: MocapFormat | None = None) -> MocapClip:
    """Read a clip.

    Raises:
        ConfigError: unreadable file, unknown unit or axis, no time information, fewer
            than two frames, or no joint that maps to a cometh keypoint (listing the
            file's joints and the mappable names).
    """
    fmt = fmt or MocapFormat()
    if fmt.units not in _UNITS:
        raise ConfigError(f"unknown mocap unit {fmt.units!r}; valid: {choices(_UNITS)}")
    if fmt.up_axis not in _UP:
        raise ConfigError(f"unknown up axis {fmt.up_axis!r}; valid: {choices(_UP)}")
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read motion file {path}: {exc.strerror}") from None
    text = raw.decode("utf-8-sig")
    rows = list(csv.reader(text.splitlines()))
    if len(rows) < 3:
        raise ConfigError(f"motion file {path}: needs a header and at least two frames")
    header = [h.strip() for h in rows[0]]
    rx = _column_regex(fmt.column_pattern)
    cols: dict[str, dict[str, int]] = {}
    for i, h in enumerate(header):
        m = rx.match(h)
        if m:
            cols.setdefault(m.group("joint"), {})[m.group("axis").upper()] = i
    explicit = dict(fmt.joint_map or {})
    joints, names = [], []
    for joint, axes in cols.items():
        ours = explicit.get(joint) or ALIASES.get(_norm(joint))
        if ours is None or set(axes) != {"X", "Y", "Z"}:
            log.info("motion file %s: ignoring joint %r", path, joint)
            continue
        if ours in names:
            raise ConfigError(f"motion file {path}: two joints map to {ours!r}")
        joints.append([axes["X"], axes["Y"], axes["Z"]])
        names.append(ours)
    if not names:
        raise ConfigError(
            f"motion file {path}: no joint maps to a cometh keypoint; joints: "
            f"{', '.join(cols) or '(none matched the column pattern)'}"
        )
    data = np.array([[_num(c) for c in r] for r in rows[1:] if r], dtype=float)
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ConfigError(f"motion file {path}: rows do not all have {len(header)} columns")
    if fmt.time_column:
        if fmt.time_column not in header:
            raise ConfigError(
                f"motion file {path}: no time column {fmt.time_column!r}; columns "
                f"start {', '.join(header[:4])}; set motion.time_column='' and "
                "motion.rate_hz for a fixed rate"
            )
        times = data[:, header.index(fmt.time_column)]
    else:
        times = np.arange(len(data)) / fmt.rate_hz
    if not (np.all(np.isfinite(times)) and np.all(np.diff(times) > 0)):
        raise ConfigError(f"motion file {path}: times must be finite and increasing")
    pos = data[:, np.array(joints)] * _UNITS[fmt.units]  # (T, J, 3)
    pos = pos @ np.array(_UP[fmt.up_axis], dtype=float).T
    if fmt.floor == "auto":
        low = np.nanmin(pos[..., 2], axis=1)
        pos[..., 2] += 0.04 - np.nanpercentile(low, 2)
    names_t = tuple(names)
    return MocapClip(
        times - times[0],
        names_t,
        pos,
        str(path),
        hashlib.sha256(raw).hexdigest(),
        _stature(names_t, pos),
    )


def _num(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


def _stature(names: tuple[str, ...], pos: FloatArray) -> float:
    """Stature from the 90th-percentile height of the highest head landmark (model ratios)."""
    for name, frac in (
        ("head_top", 1.0),
        ("head", 0.886),
        ("nose", 0.91),
        ("neck", 0.818),
        ("left_shoulder", 0.818),
    ):
        if name in names:
            z = pos[:, names.index(name), 2]
            if np.isfinite(z).any():
                return float(np.nanpercentile(z, 90) / frac)
    return 1.75


@dataclass(frozen=True)
class Placement:
    """A rigid placement: yaw (rad) about the clip's mean pelvis point ``pivot`` (2,),
    then that point moved to ``centre`` (2,); the clip starts at ``start_s``."""

    yaw_rad: float
    pivot: FloatArray
    centre: FloatArray
    start_s: float


def _clip_time(t: FloatArray, start: float, duration: float) -> FloatArray:
    tau = np.asarray(t, float) + start
    if duration <= 0:
        return np.zeros_like(tau)
    u = np.mod(tau, 2 * duration)
    return np.where(u <= duration, u, 2 * duration - u)


def _transform(xy: FloatArray, pl: Placement) -> FloatArray:
    c, s = np.cos(pl.yaw_rad), np.sin(pl.yaw_rad)
    d = xy - pl.pivot
    return np.stack([c * d[..., 0] - s * d[..., 1], s * d[..., 0] + c * d[..., 1]], -1) + pl.centre


class MocapMotion:
    """A person driven by a placed clip (always present).

    Args:
        spec: the person; clip: the loaded clip; placement: where it goes.
        names: the scene's shared landmark names.
    """

    def __init__(
        self, spec: PersonSpec, clip: MocapClip, placement: Placement, names: tuple[str, ...]
    ) -> None:
        self.spec, self.clip, self.placement, self.names = spec, clip, placement, names
        self.source = f"mocap:{clip.path}"
        self.stature_m = clip.stature_m
        idx = {n: i for i, n in enumerate(names)}
        self._cols = [(idx[n], j) for j, n in enumerate(clip.names) if n in idx]
        have = {n for n in clip.names if n in idx}
        for derived, needs in (
            ("mid_hip", ("left_hip", "right_hip")),
            ("neck", ("left_shoulder", "right_shoulder")),
            ("head_top", ("head",)),
        ):
            if derived in idx and derived not in have and all(n in have for n in needs):
                have.add(derived)
        self.available = frozenset(have)

    def pelvis_xy(self, times: FloatArray) -> FloatArray:
        """(T, 2) pelvis floor position at scene ``times``."""
        tau = _clip_time(times, self.placement.start_s, self.clip.duration_s)
        pel = self.clip.pelvis()
        xy = np.stack([np.interp(tau, self.clip.times_s, pel[:, k]) for k in range(2)], -1)
        return _transform(xy, self.placement)

    def sample(self, times: FloatArray) -> PoseSamples:
        """Interpolated, placed joints (T, L, 3); derived ``mid_hip``, ``neck`` and
        ``head_top`` (head + 0.12 stature, upright) where the clip lacks them."""
        t = np.asarray(times, dtype=float)
        tau = _clip_time(t, self.placement.start_s, self.clip.duration_s)
        c = self.clip
        i = np.clip(np.searchsorted(c.times_s, tau, side="right") - 1, 0, len(c.times_s) - 2)
        w = ((tau - c.times_s[i]) / (c.times_s[i + 1] - c.times_s[i]))[:, None, None]
        src = (1 - w) * c.positions_m[i] + w * c.positions_m[i + 1]  # (T, J, 3)
        src[..., :2] = _transform(src[..., :2], self.placement)
        out = np.full((t.size, len(self.names), 3), np.nan)
        for col, j in self._cols:
            out[:, col] = src[:, j]
        idx = {n: k for k, n in enumerate(self.names)}
        have = set(c.names)
        if "mid_hip" in idx and "mid_hip" not in have and "mid_hip" in self.available:
            out[:, idx["mid_hip"]] = 0.5 * (out[:, idx["left_hip"]] + out[:, idx["right_hip"]])
        if "neck" in idx and "neck" not in have and "neck" in self.available:
            out[:, idx["neck"]] = 0.5 * (
                out[:, idx["left_shoulder"]] + out[:, idx["right_shoulder"]]
            )
        if "head_top" in idx and "head_top" not in have and "head_top" in self.available:
            out[:, idx["head_top"]] = out[:, idx["head"]] + [0.0, 0.0, 0.12 * self.stature_m]
        return PoseSamples(self.names, out, np.ones(t.size, dtype=bool))


def place_clip(
    clip: MocapClip,
    config: SimConfig,
    times: FloatArray,
    others: Sequence[FloatArray],
    rng: np.random.Generator,
    tries: int = 200,
) -> Placement:
    """Choose a rotation, position and start time for ``clip``.

    The pelvis path over ``times`` must stay ``walk_margin_m`` inside the walls and
    ``min_separation_m + 0.2`` m from the other clips' paths ``others`` ((N, 2) each, on
    the same times); the best of ``tries`` random placements is kept (a warning is
    logged when none satisfies both).
    """
    dur = clip.duration_s
    start = 0.0
    if config.motion.random_start and dur > config.seconds + 1.0:
        start = float(rng.uniform(0.0, dur - config.seconds - 1.0))
    pel = clip.pelvis()[:, :2]
    pivot = np.nanmean(pel, axis=0)
    tau = _clip_time(times, start, dur)
    path = np.stack([np.interp(tau, clip.times_s, pel[:, k]) for k in range(2)], -1)
    half = np.array([config.room.width_m, config.room.depth_m]) / 2 - config.room.walk_margin_m
    need = config.population.min_separation_m + 0.2
    best, best_score = None, -np.inf
    for _ in range(tries):
        yaw = float(rng.uniform(-np.pi, np.pi))
        centre = (rng.random(2) * 2 - 1) * half
        pl = Placement(yaw, pivot, centre, start)
        xy = _transform(path, pl)
        inside = float(np.min(half - np.abs(xy)))
        gap = min((float(np.min(np.linalg.norm(xy - o, axis=1))) for o in others), default=np.inf)
        score = min(inside, gap - need)
        if score > best_score:
            best, best_score = pl, score
        if inside >= 0 and gap >= need:
            return pl
    log.warning(
        "motion clip %s does not fit the room away from other clips; using the best "
        "placement found",
        clip.path,
    )
    assert best is not None
    return best
