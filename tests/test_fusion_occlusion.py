"""Readings of hidden keypoints (cometh.fusion.occlusion): the segment distance against an
independent minimisation, and which readings the predicted bodies' capsules move."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from cometh.cli.fuse import run_fuse
from cometh.eval import evaluate
from cometh.fusion import Aggregator
from cometh.fusion.kernels.occlusion import closest_approach
from cometh.fusion.occlusion import occluder_segments, reveal_hidden, segment_distance
from cometh.fusion.outliers import BoneSet
from cometh.io import Frame, read_measurements, read_tracks
from cometh.sim import load_config, simulate

# A body seen from the front, facing -y (toward a camera at y = -3 m): three keypoints
# and two segments, enough to hide one behind another.
NAMES = ("left_shoulder", "left_hip", "right_shoulder", "right_hip")
CAMERA = np.array([0.0, -3.0, 1.0])


def point_segment(x: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Distance of point x to the segment [q0, q1] (the projection clamped)."""
    d = q1 - q0
    t = 0.0 if d @ d == 0 else float(np.clip((x - q0) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(x - q0 - t * d))


coords = st.lists(st.floats(-2, 2, allow_nan=False), min_size=12, max_size=12)


@settings(max_examples=200, deadline=None)
@given(coords)
def test_segment_distance_against_a_minimisation(c: list[float]) -> None:
    p0, p1, q0, q1 = np.array(c).reshape(4, 3)
    # The distance of p0 + s (p1 - p0) to the segment q is convex in s: a bounded scalar
    # minimisation finds its minimum.
    best = minimize_scalar(lambda s: point_segment(p0 + s * (p1 - p0), q0, q1),
                           bounds=(0.0, 1.0), method="bounded",
                           options={"xatol": 1e-10})  # fmt: skip
    ends = min(point_segment(p0, q0, q1), point_segment(p1, q0, q1))
    assert segment_distance(p0, p1, q0, q1) == pytest.approx(min(best.fun, ends), abs=1e-6)
    assert segment_distance(p0, p1, q0, q1) == pytest.approx(
        segment_distance(q1, q0, p1, p0), abs=1e-6
    )
    d2, at = closest_approach(p0, p1, q0, q1)  # the closest point is where it says
    assert 0.0 <= at <= 1.0
    assert point_segment(p0 + at * (p1 - p0), q0, q1) == pytest.approx(np.sqrt(d2), abs=1e-6)


def test_parallel_and_degenerate_segments() -> None:
    a, b = np.zeros(3), np.array([1.0, 0, 0])
    up, ahead = np.array([0, 0.3, 0]), np.array([1.0, 0, 0])
    assert segment_distance(a, b, a + up, b + up) == pytest.approx(0.3)
    assert segment_distance(a, b, b + 2 * ahead, b + 3 * ahead) == pytest.approx(2.0)
    assert segment_distance(a, a, b, b) == pytest.approx(1.0)
    cross = np.array([[0.5, -1, 0.2], [0.5, 1, 0.2]])
    assert segment_distance(a, a, cross[0], cross[1]) == pytest.approx(np.hypot(0.5, 0.2))


def test_occluder_segments_are_the_bones_and_the_trunk_sides() -> None:
    names = ("left_shoulder@coco", "left_shoulder", "left_hip", "right_hip", "right_shoulder")
    bones = BoneSet.build([(2, 3, 0.2)], len(names))
    a, b = occluder_segments(names, bones)
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == [(2, 3), (0, 2), (4, 3)]


def scene(behind_m: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(1, 4, 3) predicted keypoints: the left side in front of the camera, the right
    side ``behind_m`` straight behind it (hidden by the left side's trunk capsule)."""
    left_s, left_h = np.array([0.0, 0.0, 1.4]), np.array([0.0, 0.0, 0.9])
    back = np.array([0.0, behind_m, 0.0])
    pose = np.array([left_s, left_h, left_s + back, left_h + back])
    a, b = np.array([0, 2], dtype=np.int64), np.array([1, 3], dtype=np.int64)
    return pose[None], (a, b)


def unhide(reading: np.ndarray, pred: np.ndarray, segs: tuple[np.ndarray, np.ndarray],
           margin_m: float = 0.1, reads: bool = True, radius_m: float = 0.05,
           ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    return reveal_hidden(reading[None], CAMERA[None], np.array([reads]), np.array([0]),
                         np.ones((1, 4), bool), pred, np.array([True]), segs,
                         np.full((1, 4), radius_m), margin_m)  # fmt: skip


def read_at(pred: np.ndarray, k: int, depth_m: float) -> np.ndarray:
    """Readings at the predicted keypoints, keypoint k at ``depth_m`` along its ray."""
    x = pred[0].copy()
    u = (x[k] - CAMERA) / np.linalg.norm(x[k] - CAMERA)
    x[k] = CAMERA + depth_m * u
    return x


def test_a_hidden_keypoint_read_on_its_occluder_goes_back_to_its_depth() -> None:
    pred, segs = scene(0.3)
    hip = pred[0, 3]
    span = float(np.linalg.norm(hip - CAMERA))
    x = read_at(pred, 3, span - 0.3)  # read on the left hip's capsule, 0.3 m in front
    x[3] += [0.01, 0, 0.01]  # and off the predicted ray by a centimetre (its own ray kept)
    out, moved = unhide(x, pred, segs)
    assert moved.tolist() == [[False, False, False, True]]
    u = (x[3] - CAMERA) / np.linalg.norm(x[3] - CAMERA)
    assert np.cross(out[0, 3] - CAMERA, u) == pytest.approx(np.zeros(3), abs=1e-12)
    assert (out[0, 3] - CAMERA) @ u == pytest.approx((hip - CAMERA) @ u)
    np.testing.assert_array_equal(out[0, :3], x[:3])


@pytest.mark.parametrize(
    "case",
    ["not in front", "before the occluder", "not hidden", "own segment", "no depth", "unusable",
     "off"],
)  # fmt: skip
def test_readings_that_stay(case: str) -> None:
    pred, segs = scene(0.3)
    span = float(np.linalg.norm(pred[0, 3] - CAMERA))
    # On the occluder's surface (0.3 m in front, radius 0.05), except: 5 cm in front of
    # the prediction; 0.2 m in front of the occluder's surface (something nearer still,
    # such as the keypoint itself come forward).
    ahead = {"not in front": 0.05, "before the occluder": 0.55}.get(case, 0.3)
    x = read_at(pred, 3, span - ahead)
    kwargs: dict[str, float | bool] = {}
    if case == "not hidden":  # the right side beside the left one, not behind it
        pred = pred.copy()
        pred[0, 2:] += [0.4, -0.3, 0]
        x = read_at(pred, 3, float(np.linalg.norm(pred[0, 3] - CAMERA)) - 0.3)
    elif case == "own segment":  # only the hidden hip's own segment is in the way
        segs = (segs[0][1:], segs[1][1:])
        pred = pred.copy()
        pred[0, 2] = pred[0, 3] + [0, -0.3, 0.1]  # its shoulder in front of it
    elif case == "no depth":
        kwargs["reads"] = False
    elif case == "off":
        kwargs["margin_m"] = np.inf
    if case == "unusable":
        out, moved = reveal_hidden(x[None], CAMERA[None], np.array([True]), np.array([0]),
                                   np.zeros((1, 4), bool), pred, np.array([True]), segs,
                                   np.full((1, 4), 0.05), 0.1)  # fmt: skip
    else:
        out, moved = unhide(x, pred, segs, **kwargs)  # type: ignore[arg-type]
    assert not moved.any()
    np.testing.assert_array_equal(out[0], x)


def test_another_body_hides_and_missing_keypoints_end_no_capsule() -> None:
    pred, segs = scene(0.3)
    front = pred.copy()  # a second person 0.5 m in front of the first's right side
    back = pred.copy()
    back[0, :2] = np.nan  # the first person's left side unseen: no own occluder
    two = np.concatenate([back, front + np.array([0, -0.5, 0])])
    span = float(np.linalg.norm(two[0, 3] - CAMERA))
    x = read_at(two[:1], 3, span - 0.5)
    for occludes, expect in (([True, True], True), ([True, False], False)):
        _, moved = reveal_hidden(x[None], CAMERA[None], np.array([True]), np.array([0]),
                                 np.ones((1, 4), bool), two, np.array(occludes), segs,
                                 np.full((2, 4), 0.05), 0.1)  # fmt: skip
        assert bool(moved[0, 3]) is expect
        assert not moved[0, :3].any()


def test_one_camera_fuses_people_better_when_hidden_readings_are_moved(tmp_path: Path) -> None:
    # The simulator's people and its occlusion model (sphere-swept capsules of its own
    # shape, cometh.sim.occlusion) are not the fuser's: a hidden keypoint is read at the
    # depth of whatever its pixel shows. One camera, two people, 10 s.
    over = {"cameras": 1, "seconds": 10.0, "people": 2, "population.body": "anthropometric"}
    simulate(load_config(None, "panoptic", over), 0, tmp_path)
    truth = list(read_tracks(tmp_path / "groundtruth.jsonl"))
    mpjpe = {}
    for margin in (0.0, 0.1):
        agg = Aggregator(rig=tmp_path / "rig.json", config={"occlusion_margin_m": margin})
        frames: list[Frame] = []
        sink = SimpleNamespace(write=frames.append)
        run_fuse(list(read_measurements(tmp_path / "measurements.jsonl")), agg, 30.0, out=sink)
        mpjpe[margin] = evaluate(frames, truth).pose.mpjpe_m
        assert (agg.stats.readings_unhidden > 50) is (margin > 0), agg.stats
    assert mpjpe[0.1] < 0.95 * mpjpe[0.0], mpjpe  # measured 9.7 against 11.0 cm
