"""Left/right swap correction and outlier keypoint removal."""

from __future__ import annotations

import numpy as np
import pytest

from cometh.fusion.outliers import remove_outliers
from cometh.fusion.swap import correct_swap, swap_permutations
from cometh.layouts import LAYOUTS
from cometh.model import BodyModel

L = LAYOUTS["body12"]


@pytest.fixture(scope="module")
def pose() -> np.ndarray:
    body = BodyModel(1.75)
    q = body.configuration(yaw_rad=0.4, angles={"elbow_flexion_l": 1.2, "knee_flexion_r": 0.6})
    return body.keypoints(q, "body12")


def test_permutations_are_involutions() -> None:
    for lay in LAYOUTS.values():
        for perm in swap_permutations(lay).values():
            np.testing.assert_array_equal(perm[perm], np.arange(len(lay)))
    perms = swap_permutations("body12")
    assert set(perms) == {"full", "arms", "legs"}
    assert perms["full"][L.index("left_wrist")] == L.index("right_wrist")
    assert perms["arms"][L.index("left_knee")] == L.index("left_knee")


@pytest.mark.parametrize("kind", ["full", "arms", "legs"])
def test_a_swapped_detection_is_undone(pose: np.ndarray, kind: str) -> None:
    rng = np.random.default_rng(1)
    det = pose[swap_permutations("body12")[kind]] + rng.normal(scale=0.01, size=pose.shape)
    res = correct_swap(det, pose, "body12")
    assert res.swap == kind
    assert np.abs(res.keypoints_m - pose).max() < 0.05


def test_a_correct_detection_is_left_alone(pose: np.ndarray) -> None:
    det = pose + np.random.default_rng(2).normal(scale=0.02, size=pose.shape)
    det[3] = np.nan
    res = correct_swap(det, pose, "body12")
    assert res.swap == "none"
    np.testing.assert_array_equal(res.keypoints_m, det)


def _bones(height: float) -> list[tuple[int, int, float]]:
    body = BodyModel(height)
    kp = body.keypoints(body.neutral(), "body12")
    pairs = [("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
             ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
             ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
             ("right_hip", "right_knee"), ("right_knee", "right_ankle")]  # fmt: skip
    return [(L.index(a), L.index(b), float(np.linalg.norm(kp[L.index(a)] - kp[L.index(b)])))
            for a, b in pairs]  # fmt: skip


def test_a_displaced_wrist_is_removed(pose: np.ndarray) -> None:
    det = pose.copy()
    det[L.index("left_wrist")] += [0.3, 0.0, 0.0]
    res = remove_outliers(det, _bones(1.75), rel=0.25, abs_m=0.08)
    assert res.removed == (L.index("left_wrist"),)
    assert np.isnan(res.keypoints_m[L.index("left_wrist")]).all()


def test_an_elbow_breaking_two_bones_is_removed_not_its_neighbours(pose: np.ndarray) -> None:
    det = pose.copy()
    det[L.index("right_elbow")] += [0.0, -0.35, 0.0]
    res = remove_outliers(det, _bones(1.75), rel=0.25, abs_m=0.08)
    assert res.removed == (L.index("right_elbow"),)


def test_clean_noisy_detection_keeps_its_keypoints(pose: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    det = pose + rng.normal(scale=0.01, size=pose.shape)
    assert remove_outliers(det, _bones(1.75), rel=0.25, abs_m=0.08).removed == ()


def test_prediction_gate(pose: np.ndarray) -> None:
    det = pose.copy()
    det[L.index("left_ankle")] += [0.0, 0.0, 0.6]
    det[L.index("left_knee")] += [0.0, 0.0, 0.6]  # the shank stays rigid: only the gate sees it
    res = remove_outliers(det, _bones(1.75), rel=0.25, abs_m=0.08, predicted_m=pose, gate_m=0.5)
    assert set(res.removed) >= {L.index("left_ankle"), L.index("left_knee")}
