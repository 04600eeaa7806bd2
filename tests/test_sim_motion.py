"""Procedural motion on the body model: rigid bones, joint limits, feet, gait, postures."""

from __future__ import annotations

import numpy as np
import pytest

from cometh.layouts import get_layout
from cometh.sim.config import SimConfig
from cometh.sim.motion import ProceduralMotion, gait_curves
from cometh.sim.overrides import apply_overrides
from cometh.sim.people import draw_people, plan_paths
from cometh.sim.scene import Scene, build_scene
from cometh.sim.shape import landmark_names


@pytest.fixture(scope="module")
def scene() -> Scene:
    cfg = apply_overrides(SimConfig(), {"people": 4, "seconds": 12.0, "cameras": 1})
    return build_scene(cfg, seed=7)


def test_true_bone_lengths_are_constant(scene: Scene) -> None:
    lay = get_layout("body12")
    limbs = ("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle")
    rigid = [
        (lay.index(f"{s}_{a}"), lay.index(f"{s}_{b}")) for s in ("left", "right") for a, b in limbs
    ]
    rigid.append((lay.index("left_hip"), lay.index("right_hip")))  # the pelvis is one segment
    for i, truth in enumerate(scene.truth):
        present = scene.truth_present[:, i]
        for a, b in rigid:
            length = np.linalg.norm(truth[present, a] - truth[present, b], axis=-1)
            assert length.std() < 1e-5, (i, lay.keypoints[a], lay.keypoints[b])
        thigh = np.linalg.norm(
            truth[present, lay.index("left_hip")] - truth[present, lay.index("left_knee")], axis=-1
        )
        h = scene.motions[i].stature_m
        assert thigh.mean() == pytest.approx(0.245 * h, rel=0.1)


def test_statures_and_joint_limits(scene: Scene) -> None:
    for spec, motion, angles in zip(scene.people, scene.motions, scene.truth_angles, strict=True):
        assert isinstance(motion, ProceduralMotion)
        assert motion.stature_m == pytest.approx(spec.stature_m, abs=1e-9)
        assert angles is not None
        lo, hi = motion.model.lower_rad[6:], motion.model.upper_rad[6:]
        assert np.all(angles >= lo) and np.all(angles <= hi)


def test_feet_stay_on_the_floor(scene: Scene) -> None:
    lay = get_layout("body12")
    la, ra = lay.index("left_ankle"), lay.index("right_ankle")
    for i, truth in enumerate(scene.truth):
        present = scene.truth_present[:, i]
        low = np.minimum(truth[present, la, 2], truth[present, ra, 2])
        ankle_h = 0.039 * scene.motions[i].stature_m
        assert np.percentile(np.abs(low - ankle_h), 95) < 0.03


def test_gait_alternates_legs_and_scales_with_speed() -> None:
    g = gait_curves()
    hip, knee, ankle = g.hip, g.knee, g.ankle
    assert ankle(0.62) < ankle(0.45)  # push-off plantarflexion after mid-stance dorsiflexion
    ph = np.linspace(0, 1, 101)
    assert hip(0.0) == pytest.approx(hip(1.0)) and knee(ph).max() > 50
    cfg = apply_overrides(
        SimConfig(),
        {"people": 1, "seconds": 20.0, "population.stand_weight": 0, "population.work_weight": 0},
    )
    people = draw_people(cfg, 3)
    track = plan_paths(cfg, people, {}, 3)[0]
    m = ProceduralMotion(people[0], track, landmark_names("body12"), 3)
    t = np.arange(0, 20, 1 / 60)
    angles = m.joint_angles(t).angles
    walking = track.sample(t).speed > 1.0
    assert walking.sum() > 100
    hl = angles[walking, m.dof_names.index("hip_flexion_l")]
    hr = angles[walking, m.dof_names.index("hip_flexion_r")]
    assert np.corrcoef(hl, hr)[0, 1] < -0.5  # the legs swing in antiphase
    assert np.ptp(hl) > np.radians(25)
    path = track.sample(t)
    still = (path.speed < 0.05) & (np.abs(path.yaw_rate) < 0.05)
    assert np.ptp(angles[still, m.dof_names.index("knee_flexion_l")]) < np.radians(15)


def test_work_postures_reach_bend_and_crouch() -> None:
    base = {
        "people": 1,
        "seconds": 25.0,
        "population.work_weight": 1,
        "population.stand_weight": 0,
        "population.turn_weight": 0,
    }
    heads = {}
    for kind in ("reach", "bend", "crouch"):
        w = {f"population.{k}_weight": float(k == kind) for k in ("reach", "bend", "crouch")}
        sc = build_scene(apply_overrides(SimConfig(), {**base, **w, "cameras": 1}), seed=5)
        m = sc.motions[0]
        s = m.sample(sc.truth_times)
        top = s.positions_m[:, s.names.index("head_top"), 2]
        wrist = s.positions_m[:, s.names.index("left_wrist"), 2]
        heads[kind] = np.nanmin(top) / m.stature_m
        if kind == "reach":
            right = s.positions_m[:, s.names.index("right_wrist"), 2]
            assert np.nanmax(np.maximum(wrist, right)) > 0.75 * m.stature_m  # arms raised
    assert heads["crouch"] < 0.75  # crouching lowers the head a lot
    assert heads["bend"] < 0.92
    assert heads["reach"] > 0.9
