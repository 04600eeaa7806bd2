"""People: statures, proportions, smooth non-colliding paths, entering and leaving."""

from __future__ import annotations

import numpy as np
import pytest

from cometh.sim.config import SimConfig
from cometh.sim.overrides import apply_overrides
from cometh.sim.people import PATH_DT_S, door_points, draw_people, plan_paths


def test_statures_and_proportions_vary_within_bounds() -> None:
    cfg = apply_overrides(SimConfig(), {"people": 40})
    people = draw_people(cfg, seed=11)
    h = np.array([p.stature_m for p in people])
    assert h.min() >= 1.50 and h.max() <= 1.95
    assert h.max() - h.min() > 0.3
    femur = np.array([p.segment_scales["femur_l"] for p in people])
    assert 0.015 < femur.std() < 0.05  # proportion_sd = 0.03
    assert np.allclose(femur, [p.segment_scales["femur_r"] for p in people], atol=0.02)
    assert len({p.speed_mps for p in people}) == 40
    assert all(0.9 <= p.speed_mps <= 1.4 for p in people)
    # A person's draws do not depend on how many people there are.
    assert draw_people(apply_overrides(SimConfig(), {"people": 2}), seed=11)[1] == people[1]


@pytest.fixture(scope="module")
def crowded() -> tuple[SimConfig, list, tuple]:  # type: ignore[type-arg]
    cfg = apply_overrides(SimConfig(), {"people": 10, "seconds": 30.0})
    people = draw_people(cfg, seed=4)
    return cfg, plan_paths(cfg, people, {}, seed=4), people


def test_paths_never_collide(crowded: tuple) -> None:  # type: ignore[type-arg]
    cfg, tracks, _ = crowded
    xy = np.stack([t.xy for t in tracks], axis=1)
    present = np.stack([t.present for t in tracks], axis=1)
    d = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1)
    both = present[:, :, None] & present[:, None] & ~np.eye(len(tracks), dtype=bool)
    assert present.sum() > 0.8 * present.size
    assert d[both].min() >= cfg.population.min_separation_m - 1e-6


def test_paths_are_smooth_and_in_the_room(crowded: tuple) -> None:  # type: ignore[type-arg]
    _, tracks, people = crowded
    for t, p in zip(tracks, people, strict=True):
        assert t.speed.max() <= 1.3 * p.speed_mps + 1e-6
        acc = np.linalg.norm(np.diff(t.xy, 2, axis=0), axis=1) / PATH_DT_S**2
        assert np.mean(acc > 4.0) < 0.002  # bounded acceleration except rare hard stops
        inside = t.xy[t.present]
        assert np.all(np.abs(inside) < 3.0)
        yaw_rate = np.abs(np.diff(t.yaw)) / PATH_DT_S
        assert yaw_rate.max() <= 2.5 + 1e-6
    kinds = {a.kind for t in tracks for a in t.activities}
    assert kinds == {"stand", "work", "turn"}
    walking = np.concatenate([t.speed for t in tracks]) > 0.5
    assert 0.1 < walking.mean() < 0.9  # people both walk and stay


def test_people_enter_and_leave_through_the_door() -> None:
    cfg = apply_overrides(
        SimConfig(),
        {"people": 3, "seconds": 30.0, "population.enter_prob": 1.0, "population.leave_prob": 1.0},
    )
    people = draw_people(cfg, seed=2)
    assert all(p.enter_s is not None and p.leave_s is not None for p in people)
    tracks = plan_paths(cfg, people, {}, seed=2)
    door = door_points(cfg)
    door_in, door_out = door.inside, door.outside
    for p, t in zip(people, tracks, strict=True):
        assert p.enter_s is not None
        assert not t.present[t.times_s < p.enter_s].any()  # outside before entering
        first = np.argmax(t.present)
        assert t.present.any() and np.linalg.norm(t.xy[first] - door_out) < 1.6
        gone = np.flatnonzero(t.present)[-1]
        assert gone < len(t.times_s) - 1  # left before the end
        assert np.linalg.norm(t.xy[gone] - door_in) < 1.2  # ... by the door
