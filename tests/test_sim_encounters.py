"""Issue 16 scenes: close encounters, absences (door, unseen spots), near-identical pairs."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from cometh.errors import ConfigError
from cometh.layouts import get_layout
from cometh.sim import build_scene, load_config
from cometh.sim.config import SimConfig, preset
from cometh.sim.coverage import uncovered_spots
from cometh.sim.encounters import cross_goals, pass_goals, side_goals
from cometh.sim.overrides import apply_overrides
from cometh.sim.people import draw_people, plan_paths
from cometh.sim.scene import Scene

log = logging.getLogger(__name__)
LIM = np.array([2.4, 2.4])


def _pelvis_xy(scene: Scene) -> np.ndarray:
    """(N, P, 2) truth pelvis centres (mid-hip) on the floor, NaN when absent."""
    kp = list(get_layout(scene.config.layout).keypoints)
    hips = [kp.index("left_hip"), kp.index("right_hip")]
    return np.stack([t[:, hips, :2].mean(axis=1) for t in scene.truth], axis=1)


def _closest_approach(xy: np.ndarray) -> np.ndarray:
    """Closest horizontal distance (m) of every pair of people present together."""
    P = xy.shape[1]
    out = []
    for i in range(P):
        for j in range(i + 1, P):
            d = np.linalg.norm(xy[:, i] - xy[:, j], axis=1)
            if np.isfinite(d).any():
                out.append(np.nanmin(d))
    return np.array(out)


def _gaps(present: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where ``present`` is False between True stretches."""
    idx = np.flatnonzero(np.diff(present.astype(int)))
    gaps, start = [], None
    for k in idx:
        if present[k] and not present[k + 1]:
            start = k + 1
        elif start is not None:
            gaps.append((start, k + 1))
            start = None
    return gaps


# ------------------------------------------------------------------ geometry


def test_pass_lanes_are_parallel_at_the_planned_distance() -> None:
    a, b = np.array([-1.5, 0.2]), np.array([1.5, -0.4])
    g = pass_goals(a, b, 0.4, 1.0, LIM)
    assert g is not None
    da, db = g.goal_a - a, g.goal_b - b
    assert abs(da[0] * db[1] - da[1] * db[0]) < 1e-9  # parallel, opposite
    assert float(da @ db) < 0
    # Distance between the two lines = the planned lateral distance.
    u = da / np.linalg.norm(da)
    r = b - a
    assert abs(abs(r[0] * u[1] - r[1] * u[0]) - 0.4) < 1e-9
    assert pass_goals(a, a + np.array([1.0, 0.0]), 0.4, 1.0, LIM) is None  # too close to pass


def test_crossing_timing_gives_the_planned_distance() -> None:
    rng = np.random.default_rng(0)
    a, b = np.array([-2.0, -1.0]), np.array([1.0, -2.0])
    v = (1.2, 1.0)
    g = cross_goals(a, b, v, 0.4, 1.0, (rng.random((200, 2)) * 2 - 1) * LIM, LIM)
    assert g is not None
    # Two straight constant-speed walkers starting together: closest distance.
    ea = (g.goal_a - a) / np.linalg.norm(g.goal_a - a)
    eb = (g.goal_b - b) / np.linalg.norm(g.goal_b - b)
    t = np.linspace(0, 8, 8001)
    d = np.linalg.norm((a + v[0] * ea * t[:, None]) - (b + v[1] * eb * t[:, None]), axis=1)
    assert abs(d.min() - 0.4) < 0.15  # timing tolerance 0.12 s


def test_side_by_side_meets_on_the_near_side() -> None:
    a, b = np.array([1.5, 1.0]), np.array([0.0, 0.0])
    g = side_goals(a, b, 0.45, 3.0, np.linspace(-3, 3, 12), LIM)
    assert g is not None
    assert abs(np.linalg.norm(g.meet - b) - 0.45) < 1e-9
    assert float((g.meet - b) @ (a - b)) >= 0
    assert np.allclose(g.goal_a - g.goal_b, g.meet - b)  # parallel lines, same spacing


# ------------------------------------------------------------------ encounters


@pytest.fixture(scope="module")
def crowd() -> Scene:
    return build_scene(load_config(None, "crowd", {"seconds": 30.0, "cameras": 1}), seed=0)


def test_crowd_scene_has_close_passes(crowd: Scene) -> None:
    """A 7-person 30 s crowd scene: several pairs come within 0.5 m (truth mid-hips)."""
    assert crowd.config.people == 7
    closest = _closest_approach(_pelvis_xy(crowd))
    log.info("crowd seed 0 closest approach per pair (m): %s", np.round(np.sort(closest), 3))
    print("closest approach per pair (m):", np.round(np.sort(closest), 3))
    assert (closest < 0.5).sum() >= 3
    # Without encounters the same crowd keeps its distance.
    calm = apply_overrides(crowd.config, {"population.encounter_prob": 0.0})
    far = _closest_approach(_pelvis_xy(build_scene(calm, seed=0)))
    assert (far < 0.5).sum() < (closest < 0.5).sum()


def test_encounters_reach_their_plan_and_respect_the_floor() -> None:
    achieved: dict[str, list[float]] = {"pass": [], "cross": [], "side": []}
    planned: dict[str, list[float]] = {"pass": [], "cross": [], "side": []}
    for seed in range(8):
        cfg = apply_overrides(preset("crowd"), {"seconds": 30.0})
        tracks = plan_paths(cfg, draw_people(cfg, seed), {}, seed)
        xy = np.stack([t.xy for t in tracks], axis=1)
        present = np.stack([t.present for t in tracks], axis=1)
        times = tracks[0].times_s
        d_all = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1)
        both = present[:, :, None] & present[:, None] & ~np.eye(len(tracks), dtype=bool)
        assert d_all[both].min() >= cfg.population.min_separation_m - 1e-6  # hard floor
        for i, t in enumerate(tracks):
            for e in t.encounters:
                if e.partner < i or e.start_s > cfg.seconds - 8:
                    continue
                w = (times >= e.start_s) & (times < e.start_s + 8) & present[:, i]
                w &= present[:, e.partner]
                d = np.linalg.norm(xy[w, i] - xy[w, e.partner], axis=1)
                achieved[e.kind].append(float(d.min()))
                planned[e.kind].append(e.planned_m)
    for kind in achieved:
        a, p = np.array(achieved[kind]), np.array(planned[kind])
        log.info("%s: planned %s achieved %s", kind, np.round(p, 2), np.round(a, 2))
        print(kind, "planned", np.round(p, 2), "achieved", np.round(a, 2))
        assert len(a) >= 3, kind
        # Most encounters come within 0.15 m of their plan (others get in the way).
        assert np.mean(np.abs(a - p) < 0.15) >= 0.5, kind
        assert np.median(a) < 0.6, kind


def test_encounter_parameters_are_checked() -> None:
    cfg = apply_overrides(preset("crowd"), {"population.pass_distance_min_m": 0.8})
    with pytest.raises(ConfigError, match="pass_distance_min must not exceed"):
        plan_paths(cfg, draw_people(cfg, 0), {}, 0)
    cfg = apply_overrides(
        preset("crowd"),
        {"population.pass_weight": 0, "population.cross_weight": 0, "population.side_weight": 0},
    )
    with pytest.raises(ConfigError, match="side_weight must be > 0"):
        plan_paths(cfg, draw_people(cfg, 0), {}, 0)


def test_features_off_leave_paths_unchanged() -> None:
    """With their probabilities at 0 the new parameters change nothing."""
    base = apply_overrides(SimConfig(), {"people": 6, "seconds": 15.0})
    tweaked = apply_overrides(
        base,
        {
            "population.pass_distance_max_m": 0.9,
            "population.side_weight": 3.0,
            "population.absence_max_s": 50.0,
            "population.min_separation_m": 0.6,
        },
    )
    a = plan_paths(base, draw_people(base, 3), {}, 3)
    b = plan_paths(tweaked, draw_people(tweaked, 3), {}, 3)
    for ta, tb in zip(a, b, strict=True):
        assert np.array_equal(ta.xy, tb.xy) and ta.activities == tb.activities
        assert ta.encounters == ()


# ------------------------------------------------------------------ absences


def test_absence_by_the_door_one_camera() -> None:
    """One person, one camera: out by the door, unseen while away, back with the same id."""
    cfg = load_config(
        None,
        "absences",
        {
            "people": 1,
            "cameras": 1,
            "seconds": 60.0,
            "population.offview_prob": 0.0,
            "population.enter_prob": 0.0,
            "population.leave_prob": 0.0,
        },
    )
    scene = build_scene(cfg, seed=1)
    present = scene.truth_present[:, 0]
    gaps = _gaps(present)
    durations = [(b - a) / cfg.truth_rate_hz for a, b in gaps]
    log.info("absences (s): %s", np.round(durations, 2))
    print("absences (s):", np.round(durations, 2))
    assert gaps and all(d >= cfg.population.absence_min_s for d in durations)
    assert np.isnan(scene.truth[0][~present]).all()  # absent: no truth
    out = scene.outputs[0]
    t_cap = out.schedule.true_time_s
    for a, b in gaps:
        t0, t1 = scene.truth_times[a], scene.truth_times[b - 1]
        away = (t_cap > t0 + 0.05) & (t_cap < t1 - 0.05)
        assert away.sum() > 10
        assert not out.in_view[away, 0].any()
        frames = np.flatnonzero(away)
        assert not np.isin(out.frame[out.person == 0], frames).any()  # no detection
    # Seen again after the last absence, with the same id.
    after = t_cap > scene.truth_times[gaps[-1][1]] + 3.0
    assert np.isin(out.frame[out.person == 0], np.flatnonzero(after)).any()


def test_unseen_spot_one_camera() -> None:
    """One camera: a person stays in the room where the camera cannot see them."""
    over = {"people": 1, "cameras": 1, "seconds": 60.0, "population.reenter_prob": 0.0,
            "population.offview_prob": 0.6, "population.enter_prob": 0.0,
            "population.leave_prob": 0.0}  # fmt: skip
    cfg = load_config(None, "absences", over)
    assert len(uncovered_spots(cfg, 0)) > 0
    assert len(uncovered_spots(apply_overrides(cfg, {"cameras": 5}), 0)) == 0
    scene = build_scene(cfg, seed=0)
    out = scene.outputs[0]
    samples = scene.motions[0].sample(out.schedule.true_time_s)
    unseen = samples.present & ~out.in_view[:, 0]
    runs = _gaps(~unseen)  # stretches of "present but unseen"
    rate = out.schedule.true_time_s.size / cfg.seconds
    longest = max(((b - a) / rate for a, b in runs), default=0.0)
    log.info("longest stretch in the room unseen by the camera: %.1f s", longest)
    print(f"longest unseen stretch in the room: {longest:.1f} s")
    assert longest >= cfg.population.absence_min_s
    assert not np.isin(out.frame[out.person == 0], np.flatnonzero(unseen)).any()


# ------------------------------------------------------------------ twins


@pytest.mark.parametrize("body", ["model", "anthropometric"])
def test_twin_pairs_are_near_identical(body: str) -> None:
    cfg = apply_overrides(
        SimConfig(), {"people": 5, "population.twin_pairs": 2, "population.body": body}
    )
    people = draw_people(cfg, seed=5)
    assert [p.twin_of for p in people] == [None, 0, None, 2, None]
    for k in (0, 2):
        a, b = people[k], people[k + 1]
        assert abs(b.stature_m / a.stature_m - 1) <= 0.005
        assert abs(b.build / a.build - 1) <= 0.005
        assert b.speed_mps != a.speed_mps  # they still move differently
        if body == "model":
            assert a.segment_scales.keys() == b.segment_scales.keys()
            ratios = [b.segment_scales[s] / a.segment_scales[s] for s in a.segment_scales]
        else:
            assert a.anthropometry is not None and b.anthropometry is not None
            assert a.anthropometry.sex == b.anthropometry.sex
            la, lb = a.anthropometry.lengths, b.anthropometry.lengths
            ratios = [lb[s] / la[s] for s in la]
        assert np.all(np.abs(np.array(ratios) - 1) <= 0.005 + 1e-6)
    # Unrelated people differ by much more.
    assert abs(people[4].stature_m / people[0].stature_m - 1) > 0.005
    # Non-twins are drawn as without twin_pairs.
    plain = draw_people(apply_overrides(cfg, {"population.twin_pairs": 0}), seed=5)
    assert plain[0] == people[0] and plain[4] == people[4]


# ------------------------------------------------------------------ presets


def test_crowd_and_absences_presets() -> None:
    pan, harsh, crowd = preset("panoptic"), preset("harsh"), preset("crowd")
    assert crowd.people == 7 and crowd.population.encounter_prob > 0
    assert crowd.population.min_separation_m == 0.25
    for name in ("kp2d_sigma_scale", "depth_noise_scale", "swap_body_prob", "miss_prob",
                 "ghost_rate", "processing_latency_sd_s", "network_delay_median_s"):  # fmt: skip
        c, p, h = (getattr(x.device, name) for x in (crowd, pan, harsh))
        assert p < c <= h, name
    assert crowd.device.occluded_missing_prob >= 0.5
    absences = preset("absences")
    assert absences.population.reenter_prob > 0 and absences.device == pan.device
