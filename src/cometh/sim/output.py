"""Writing a computed scene: the five files of a scene directory.

- ``measurements.jsonl`` (through :class:`cometh.io.MeasurementWriter`), in arrival order;
- ``labels.jsonl``, one line per message in the same order (evaluation only);
- ``groundtruth.jsonl`` (through :class:`cometh.io.TrackWriter`);
- ``rig.json`` (through :func:`cometh.io.save_rig`), the nominal calibration;
- ``scene.json``, every parameter and drawn constant (sorted keys, indented).

Floats are rounded before the records are built (positions 1e-5 m, times 1e-6 s,
confidences 1e-3, descriptors 1e-6, angles 1e-5 rad, scene.json 1e-9), and ``-0.0`` is
written as ``0.0``, so a seed gives the same bytes. Detections carry a ``descriptor``
only when ``device.descriptor_dim`` > 0.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError
from cometh.io import Body, Detection, Frame, MeasurementWriter, Message, Rig, TrackWriter, save_rig
from cometh.io._atomic import AtomicFile, write_text_atomic
from cometh.layouts import get_layout
from cometh.sim.detector import EFFECTS
from cometh.sim.mocap import MocapMotion
from cometh.sim.overrides import config_to_obj, device_config

if TYPE_CHECKING:
    from cometh.sim.scene import Scene

__all__ = ["FILES", "DeviceSummary", "PersonSummary", "SceneSummary", "write_scene"]

FloatArray = NDArray[np.float64]
FILES = ("measurements.jsonl", "labels.jsonl", "groundtruth.jsonl", "rig.json", "scene.json")
"""The files of a scene directory."""


@dataclass(frozen=True)
class PersonSummary:
    """A person of the scene: id, stature (m), motion source, fraction of truth frames
    present."""

    id: int
    stature_m: float
    source: str
    present_fraction: float


@dataclass(frozen=True)
class DeviceSummary:
    """A device: id, camera model, rate (Hz), frames captured, messages sent, messages lost
    on the network, frames skipped (device busy), true-person detections, ghosts."""

    id: str
    camera_model: str
    rate_hz: float
    captures: int
    messages: int
    dropped: int
    skipped: int
    detections: int
    ghosts: int


@dataclass(frozen=True)
class SceneSummary:
    """What :func:`simulate` wrote."""

    out_dir: Path
    seed: int
    seconds: float
    layout: str
    truth_frames: int
    messages: int
    detections: int
    people: tuple[PersonSummary, ...]
    devices: tuple[DeviceSummary, ...]
    files: tuple[str, ...] = FILES


def _r(x: FloatArray, digits: int) -> FloatArray:
    return np.round(np.asarray(x, dtype=float), digits) + 0.0


def _round_obj(obj: Any, digits: int = 9) -> Any:
    if isinstance(obj, float):
        return round(obj, digits) + 0.0
    if isinstance(obj, dict):
        return {k: _round_obj(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_round_obj(v, digits) for v in obj]
    if isinstance(obj, np.ndarray):
        return _round_obj(obj.tolist(), digits)
    if isinstance(obj, np.generic):
        return _round_obj(obj.item(), digits)
    return obj


def _swap_text(bits: int) -> str:
    return "+".join(k for k, b in (("body", 1), ("arms", 2), ("legs", 4)) if bits & b)


def _effects_texts(codes: NDArray[np.uint8]) -> list[str]:
    """One string per row of effect codes (n, K)."""
    if codes.size == 0:
        return [""] * len(codes)
    chars = np.frombuffer(EFFECTS.encode("ascii"), dtype="S1")[codes]
    return [
        row.decode("ascii") for row in np.ascontiguousarray(chars).view(f"S{codes.shape[1]}")[:, 0]
    ]


def _messages(scene: Scene) -> Iterator[tuple[Message, dict[str, Any]]]:
    """Every sent message with its label line, in arrival order."""
    layout = get_layout(scene.config.layout).name
    queue = []
    rounded = {}
    for out in scene.outputs:
        sch = out.schedule
        starts = np.searchsorted(out.frame, np.arange(sch.true_time_s.size + 1))
        rounded[out.camera.index] = (
            _r(out.keypoints_m, 5),
            _r(out.confidence, 3),
            _effects_texts(out.effects),
            _r(out.descriptors, 6) if out.descriptors.shape[1] else None,
        )
        for fi in np.flatnonzero(~sch.dropped & ~sch.skipped):
            queue.append((float(sch.arrival_s[fi]), out.camera.index, int(fi), out, starts))
    queue.sort(key=lambda q: (q[0], q[1], q[2]))
    ids = [p.id for p in scene.people]
    for arrival, _, f, out, starts in queue:
        sch = out.schedule
        a, b = starts[f], starts[f + 1]
        kps, conf, effects, desc = rounded[out.camera.index]
        dets = [Detection(kps[i], conf[i], None if desc is None else desc[i]) for i in range(a, b)]
        msg = Message(out.camera.id, round(float(sch.timestamp_s[f]), 6) + 0.0, layout, dets)
        person = out.person[a:b]
        label = {
            "device": out.camera.id,
            "timestamp": msg.timestamp,
            "true_time": round(float(sch.true_time_s[f]), 6) + 0.0,
            "arrival_time": round(arrival, 6) + 0.0,
            "person_ids": [ids[p] if p >= 0 else -1 for p in person],
            "in_view": [ids[p] for p in np.flatnonzero(out.in_view[f])],
            "swaps": [_swap_text(int(s)) for s in out.swap[a:b]],
            "effects": effects[a:b],
        }
        yield msg, label


def _scene_obj(scene: Scene, counts: dict[str, dict[str, int]]) -> dict[str, Any]:
    cfg = scene.config
    try:
        version = metadata.version("cometh")
    except metadata.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    devices = []
    for cam, out in zip(scene.cameras, scene.outputs, strict=True):
        c = out.schedule.params
        devices.append(
            {
                "id": cam.id,
                "camera_model": cam.model.name,
                "rate_hz": cam.rate_hz,
                "true_position_m": cam.position_m,
                "true_rotation": cam.R_world_camera,
                "nominal_position_m": cam.nominal_position_m,
                "nominal_rotation": cam.nominal_R_world_camera,
                "clock": {"phase_s": c.phase_s, "offset_s": c.offset_s, "drift_ppm": c.drift_ppm},
                **counts[cam.id],
                "settings": dataclasses.asdict(device_config(cfg, cam.id)),
            }
        )
    people = []
    for i, (spec, motion) in enumerate(zip(scene.people, scene.motions, strict=True)):
        entry: dict[str, Any] = {
            "id": spec.id,
            "stature_m": motion.stature_m,
            "build": spec.build,
            "speed_mps": spec.speed_mps,
            "segment_scales": dict(sorted(spec.segment_scales.items())),
            "enter_s": spec.enter_s,
            "leave_s": spec.leave_s,
            "source": motion.source,
            "noise_factor": float(scene.person_factor[i]),
            "present_fraction": float(scene.truth_present[:, i].mean()),
        }
        if spec.anthropometry is not None:
            del entry["segment_scales"]
            entry["anthropometry"] = spec.anthropometry.to_obj()
        if isinstance(motion, MocapMotion):
            del entry["segment_scales"], entry["speed_mps"]
            pl = motion.placement
            entry["clip"] = {
                "path": motion.clip.path,
                "sha256": motion.clip.sha256,
                "duration_s": motion.clip.duration_s,
                "yaw_rad": pl.yaw_rad,
                "pivot_m": pl.pivot,
                "centre_m": pl.centre,
                "start_s": pl.start_s,
            }
        people.append(entry)
    obj = {
        "format": "cometh-sim-scene",
        "format_version": 1,
        "cometh_version": version,
        "seed": scene.seed,
        "config": config_to_obj(cfg),
        "devices": devices,
        "people": people,
        "truth": {
            "frames": int(scene.truth_times.size),
            "rate_hz": cfg.truth_rate_hz,
            "layout": cfg.layout,
        },
        "files": list(FILES),
        "effect_codes": EFFECTS,
    }
    return dict(_round_obj(obj))


def write_scene(scene: Scene, out_dir: str | Path) -> SceneSummary:
    """Write a computed scene's files into ``out_dir`` (created; files overwritten)."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory {out}: {exc.strerror}") from None
    layout = get_layout(scene.config.layout).name
    counts = {
        o.camera.id: {
            "captures": int(o.schedule.true_time_s.size),
            "messages": 0,
            "dropped": int(o.schedule.dropped.sum()),
            "skipped": int(o.schedule.skipped.sum()),
            "detections": 0,
            "ghosts": 0,
        }
        for o in scene.outputs
    }
    n_msg = n_det = 0
    with (
        MeasurementWriter(out / "measurements.jsonl") as mw,
        AtomicFile(out / "labels.jsonl") as lw,
    ):
        for msg, label in _messages(scene):
            mw.write(msg)
            lw.write(json.dumps(label, separators=(",", ":")) + "\n")
            c = counts[msg.device]
            c["messages"] += 1
            ghosts = sum(1 for p in label["person_ids"] if p < 0)
            c["ghosts"] += ghosts
            c["detections"] += len(label["person_ids"]) - ghosts
            n_msg += 1
            n_det += len(label["person_ids"])
    truth = [_r(x, 5) for x in scene.truth]
    angles = [None if a is None else _r(a, 5).tolist() for a in scene.truth_angles]
    with TrackWriter(out / "groundtruth.jsonl") as tw:
        for k, t in enumerate(scene.truth_times):
            bodies = []
            for i, spec in enumerate(scene.people):
                if not scene.truth_present[k, i]:
                    continue
                rows = angles[i]
                ja = None if rows is None else dict(zip(scene.truth_dofs[i], rows[k], strict=True))
                stature = round(scene.motions[i].stature_m, 4)
                bodies.append(Body(spec.id, truth[i][k], ja, stature))
            tw.write(Frame(float(t), layout, bodies))
    rig = []
    for cam in scene.cameras:
        dev = device_config(scene.config, cam.id)
        rig.append(cam.to_device(1.0 if dev.surface_depth and dev.declare_surface else 0.0))
    save_rig(out / "rig.json", Rig(tuple(rig)))
    write_text_atomic(
        out / "scene.json",
        json.dumps(_scene_obj(scene, counts), indent=2, sort_keys=True, allow_nan=False) + "\n",
    )
    devices = tuple(
        DeviceSummary(c.id, c.model.name, c.rate_hz, **counts[c.id]) for c in scene.cameras
    )
    people = tuple(
        PersonSummary(
            s.id, round(m.stature_m, 4), m.source, float(scene.truth_present[:, i].mean())
        )
        for i, (s, m) in enumerate(zip(scene.people, scene.motions, strict=True))
    )
    return SceneSummary(
        out,
        scene.seed,
        scene.config.seconds,
        layout,
        int(scene.truth_times.size),
        n_msg,
        n_det,
        people,
        devices,
    )
