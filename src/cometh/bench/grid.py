"""The benchmark grid: methods x camera subsets x people x seeds (paper tables 2-3).

Every (people, seed) pair is one simulated scene with ``rig_cameras`` cameras; a camera
count c is scored on ``subsets`` subsets of c of those cameras (a seeded sample of the
C(rig_cameras, c) subsets, or all of them when there are fewer), so all camera counts
see the same people and the same detections.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from cometh.baselines import METHODS
from cometh.errors import ConfigError

__all__ = [
    "BenchGrid",
    "BenchJob",
    "SceneSpec",
    "camera_subsets",
    "expand",
    "full_grid",
    "quick_grid",
]


@dataclass(frozen=True)
class SceneSpec:
    """One simulated scene: ``people`` people, ``cameras`` cameras, ``seconds`` long,
    simulator ``seed``, optional mocap clips (``motion.files``). ``key`` names its folder."""

    people: int
    seed: int
    cameras: int
    seconds: float
    motion_files: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        clip = "_mocap" if self.motion_files else ""
        return f"p{self.people}_s{self.seed}_c{self.cameras}_{self.seconds:g}s{clip}"


@dataclass(frozen=True)
class BenchJob:
    """One fuser run: ``method`` on the ``devices`` of ``scene``.

    ``keep_tracks`` asks for the output trajectories (figure 4)."""

    method: str
    scene: SceneSpec
    devices: tuple[str, ...]
    keep_tracks: bool = False

    @property
    def cameras(self) -> int:
        return len(self.devices)


@dataclass(frozen=True)
class BenchGrid:
    """What to run.

    Attributes:
        methods: fusers (see :data:`cometh.baselines.METHODS`).
        cameras: camera counts (each ≤ ``rig_cameras``).
        people: people per scene.
        seeds: simulator seeds.
        seconds: scene duration, s.
        subsets: camera subsets scored per count.
        rig_cameras: cameras of each simulated scene.
        motion_files: mocap clips for the simulator (empty: procedural motion).
        figure_people, figure_cameras: the scene (first seed, first subset) whose
            trajectories figure 4 draws.
        rate_hz: tick rate of the fusers and of the truth.
    """

    methods: tuple[str, ...] = METHODS
    cameras: tuple[int, ...] = (1, 2, 3, 4, 5)
    people: tuple[int, ...] = (2, 3, 7)
    seeds: tuple[int, ...] = (0, 1, 2)
    seconds: float = 20.0
    subsets: int = 2
    rig_cameras: int = 5
    motion_files: tuple[str, ...] = field(default_factory=tuple)
    figure_people: int = 3
    figure_cameras: int = 3
    rate_hz: float = 30.0

    def __post_init__(self) -> None:
        bad = [m for m in self.methods if m not in METHODS]
        if bad:
            raise ConfigError(f"unknown method(s) {bad}; valid methods: {', '.join(METHODS)}")
        if not self.methods or not self.cameras or not self.people or not self.seeds:
            raise ConfigError("the grid needs at least one method, camera count, people, seed")
        if any(c < 1 or c > self.rig_cameras for c in self.cameras):
            raise ConfigError(f"camera counts must be within 1..{self.rig_cameras}")

    def scenes(self) -> list[SceneSpec]:
        """Every scene of the grid, in (people, seed) order."""
        return [
            SceneSpec(p, s, self.rig_cameras, self.seconds, self.motion_files)
            for p in self.people
            for s in self.seeds
        ]


def quick_grid(seconds: float = 10.0) -> BenchGrid:
    """The ``--quick`` grid: cameras {1, 2, 3, 5} x people {2, 3, 7} x one seed, 10 s."""
    return BenchGrid(cameras=(1, 2, 3, 5), seeds=(0,), seconds=seconds, subsets=1)


def full_grid() -> BenchGrid:
    """The full grid: cameras 1-5 x people {2, 3, 7} x 3 seeds x 2 subsets, 20 s."""
    return BenchGrid()


def camera_subsets(n_rig: int, count: int, k: int, seed: int) -> list[tuple[int, ...]]:
    """``k`` subsets of ``count`` of ``n_rig`` cameras: all when there are at most k, else a
    sample seeded by ``seed`` and ``count`` (deterministic), in index order."""
    combos = list(itertools.combinations(range(n_rig), count))
    if len(combos) <= k:
        return combos
    rng = np.random.default_rng([seed, count])
    pick = sorted(rng.choice(len(combos), size=k, replace=False).tolist())
    return [combos[i] for i in pick]


def expand(grid: BenchGrid) -> list[BenchJob]:
    """Every job of ``grid``: methods x scenes x camera subsets (devices ``cam<i>``)."""
    jobs: list[BenchJob] = []
    for scene in grid.scenes():
        for c in grid.cameras:
            subsets = camera_subsets(grid.rig_cameras, c, grid.subsets, scene.seed)
            for i, sub in enumerate(subsets):
                fig = (
                    scene.people == grid.figure_people
                    and c == grid.figure_cameras
                    and scene.seed == grid.seeds[0]
                    and i == 0
                )
                devices = tuple(f"cam{j}" for j in sub)
                # raw output has a new id per detection: no trajectories to draw
                jobs.extend(BenchJob(m, scene, devices, fig and m != "raw") for m in grid.methods)
    return jobs
