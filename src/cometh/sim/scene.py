"""A whole scene: people, rig, truth and every device's messages, written to a directory.

:func:`build_scene` computes a scene in memory (:class:`Scene`); :func:`simulate` also
writes it:

- ``measurements.jsonl``: what the devices send, in arrival order (docs/formats.md);
- ``rig.json``: the devices with their *calibrated* (nominal) extrinsics;
- ``groundtruth.jsonl``: every present person at ``k / truth_rate_hz``, with stature and
  (procedural people) true joint angles;
- ``labels.jsonl``: one line per message, same order, for evaluation only (never read by
  fusers): true capture and arrival times, the true person of each detection (-1 for a
  ghost), who was in view, the swaps and per-keypoint effect codes;
- ``scene.json``: the seed, every parameter, and the drawn constants (true camera poses,
  clocks, people, clip placements).

Output is deterministic: a seed gives the same bytes (coordinates rounded to 1e-5 m,
times to 1 us, confidences to 1e-3, keys in a fixed order).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError
from cometh.layouts import get_layout
from cometh.model import BodyModel
from cometh.sim.clock import draw_clock, schedule
from cometh.sim.config import SimConfig
from cometh.sim.detector import DeviceOutput, render_device
from cometh.sim.mocap import MocapClip, MocapFormat, MocapMotion, load_mocap_csv, place_clip
from cometh.sim.motion import PersonMotion, ProceduralMotion
from cometh.sim.output import FILES, DeviceSummary, PersonSummary, SceneSummary, write_scene
from cometh.sim.overrides import device_config, validate
from cometh.sim.people import PATH_DT_S, PersonSpec, draw_people, plan_paths
from cometh.sim.processes import rng_for
from cometh.sim.rig import SimCamera, place_cameras
from cometh.sim.shape import BodyShape, body_shape, landmark_names

__all__ = [
    "FILES",
    "DeviceSummary",
    "PersonSummary",
    "Scene",
    "SceneSummary",
    "build_scene",
    "simulate",
    "write_scene",
]

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]
ProgressFn = Callable[[Iterable[Any], int, str], Iterable[Any]]


@dataclass
class Scene:
    """A computed scene (in memory).

    Attributes:
        config, seed: what it was made from.
        cameras: the rig; people: the people; motions: their motion sources.
        shapes: their body capsules; person_factor: (P,) per-person noise factors.
        truth_times: (N,) truth timestamps; truth: per person (N, K, 3) keypoints (NaN
            absent); truth_present: (N, P); truth_angles: per person (N, 43) or None.
        outputs: per device, what it produced.
    """

    config: SimConfig
    seed: int
    cameras: tuple[SimCamera, ...]
    people: tuple[PersonSpec, ...]
    motions: list[PersonMotion]
    shapes: list[BodyShape]
    person_factor: FloatArray
    truth_times: FloatArray
    truth: list[FloatArray]
    truth_present: NDArray[np.bool_]
    truth_angles: list[FloatArray | None]
    truth_dofs: list[tuple[str, ...]]
    outputs: list[DeviceOutput]
    clips: dict[int, MocapClip]


class _Builder:
    """Computes a scene in steps (people, truth, one step per device) for a progress bar."""

    def __init__(self, config: SimConfig, seed: int) -> None:
        self.config, self.seed = config, seed
        self.layout = get_layout(config.layout).name
        self.names = landmark_names(self.layout)
        self.cameras: tuple[SimCamera, ...] = ()
        self.people: tuple[PersonSpec, ...] = ()
        self.motions: list[PersonMotion] = []
        self.shapes: list[BodyShape] = []
        self.person_factor = np.zeros(0)
        self.clips: dict[int, MocapClip] = {}
        self.template = np.zeros((0, 3))
        self.truth_times = np.zeros(0)
        self.truth: list[FloatArray] = []
        self.truth_present = np.zeros((0, 0), dtype=bool)
        self.truth_angles: list[FloatArray | None] = []
        self.truth_dofs: list[tuple[str, ...]] = []
        self.outputs: list[DeviceOutput] = []

    def steps(self) -> list[Callable[[], None]]:
        devices = [functools.partial(self.device, i) for i in range(self.config.cameras)]
        return [self.population, self.ground_truth, *devices]

    def population(self) -> None:
        """People, rig, clips, paths, motions, body shapes and noise factors."""
        config, seed = self.config, self.seed
        self.people = draw_people(config, seed)
        self.cameras = place_cameras(config, seed)
        n_grid = int(np.ceil((config.seconds + 1.0) / PATH_DT_S)) + 1
        grid = np.arange(n_grid, dtype=np.float64) * np.float64(PATH_DT_S)
        fmt = MocapFormat.from_config(config.motion)
        cache: dict[str, MocapClip] = {}
        mocap: dict[int, MocapMotion] = {}
        for spec in self.people:
            if spec.motion_file is None:
                continue
            if spec.motion_file not in cache:
                cache[spec.motion_file] = load_mocap_csv(spec.motion_file, fmt)
            clip = self.clips[spec.id] = cache[spec.motion_file]
            others = [m.pelvis_xy(grid) for m in mocap.values()]
            pl = place_clip(clip, config, grid, others, rng_for(seed, "mocap", spec.id))
            mocap[spec.id] = MocapMotion(spec, clip, pl, self.names)
        prescribed = {i: m.pelvis_xy(grid) for i, m in mocap.items()}
        tracks = plan_paths(config, self.people, prescribed, seed)
        pc = config.population
        weights = (pc.reach_weight, pc.bend_weight, pc.crouch_weight)
        for s in self.people:
            motion = mocap.get(s.id) or ProceduralMotion(s, tracks[s.id], self.names, seed, weights)
            self.motions.append(motion)
            self.shapes.append(
                body_shape(self.names, motion.available, motion.stature_m, s.build, self.layout)
            )
        sd = config.device.person_noise_sd
        self.person_factor = np.array(
            [
                np.exp(sd * rng_for(seed, "person", s.id, "noise").standard_normal())
                for s in self.people
            ]
        )
        model = BodyModel(1.75)
        self.template = model.keypoints(model.neutral(), self.layout)

    def ground_truth(self) -> None:
        """Everyone at ``k / truth_rate_hz``."""
        n = int(np.ceil(self.config.seconds * self.config.truth_rate_hz - 1e-9))
        self.truth_times = np.arange(n) / self.config.truth_rate_hz
        K = len(get_layout(self.layout))
        present = []
        for m in self.motions:
            s = m.sample(self.truth_times)
            self.truth.append(s.positions_m[:, :K])
            self.truth_angles.append(s.joint_angles)
            self.truth_dofs.append(s.dof_names)
            present.append(s.present)
        self.truth_present = np.stack(present, axis=1)

    def device(self, index: int) -> None:
        """What device ``index`` captures and sends."""
        cam = self.cameras[index]
        dev = device_config(self.config, cam.id)
        clock = draw_clock(dev, cam.rate_hz, rng_for(self.seed, "device", cam.index, "clock"))
        sched = schedule(
            clock, dev, self.config.seconds, rng_for(self.seed, "device", cam.index, "net")
        )
        samples = [m.sample(sched.true_time_s) for m in self.motions]
        statures = np.array([m.stature_m for m in self.motions])
        self.outputs.append(
            render_device(
                cam,
                dev,
                sched,
                samples,
                self.shapes,
                statures,
                self.person_factor,
                self.layout,
                self.config.room,
                self.template,
                self.seed,
            )
        )

    def scene(self) -> Scene:
        return Scene(
            self.config,
            self.seed,
            self.cameras,
            self.people,
            self.motions,
            self.shapes,
            self.person_factor,
            self.truth_times,
            self.truth,
            self.truth_present,
            self.truth_angles,
            self.truth_dofs,
            self.outputs,
            self.clips,
        )


def build_scene(config: SimConfig, seed: int, progress: ProgressFn | None = None) -> Scene:
    """Compute a scene in memory.

    Raises:
        ConfigError: invalid configuration or unreadable motion file.
    """
    validate(config)
    if seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed}")
    builder = _Builder(config, seed)
    steps = builder.steps()
    for step in progress(steps, len(steps), "simulate") if progress else steps:
        step()
    return builder.scene()


def simulate(
    config: SimConfig, seed: int, out_dir: str | Path, progress: ProgressFn | None = None
) -> SceneSummary:
    """Generate a scene and write it to ``out_dir``.

    Args:
        config: the configuration (see :mod:`cometh.sim.config`).
        seed: non-negative integer; the same seed and configuration give the same bytes.
        out_dir: output directory (created).
        progress: optional wrapper ``progress(items, total, label)`` around the steps.

    Returns:
        A summary of what was written.
    """
    return write_scene(build_scene(config, seed, progress), out_dir)
