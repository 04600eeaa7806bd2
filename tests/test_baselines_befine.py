"""BeFine-style fuser: non-assignment Hungarian, clustering of views, stable ids."""

import numpy as np

from cometh.baselines import BeFineFuser
from cometh.baselines.befine import assign_with_nonassignment
from cometh.io import Detection, Message

_OFFSETS = np.random.default_rng(1).normal(scale=0.3, size=(12, 3))


def test_non_assignment_cost_decides_what_is_matched() -> None:
    cost = np.array([[0.1, 0.9], [0.8, 0.7]])
    res = assign_with_nonassignment(cost, 0.3)
    assert res.pairs == [(0, 0)]  # 0.7 > 2 x 0.3: cheaper to leave both unmatched
    assert res.unassigned_bodies == [1] and res.unassigned_detections == [1]
    res = assign_with_nonassignment(cost, 0.4)
    assert sorted(res.pairs) == [(0, 0), (1, 1)]
    empty = assign_with_nonassignment(np.zeros((0, 2)), 0.3)
    assert empty.unassigned_detections == [0, 1]


def test_views_of_one_person_fuse_into_one_body_with_a_stable_id() -> None:
    f = BeFineFuser()
    ids = []
    for k in range(10):
        t = k / 30
        for dev, shift in (("a", 0.02), ("b", -0.02)):
            dets = [Detection(_OFFSETS + np.array([0.3 * t + shift, 0, 1])),
                    Detection(_OFFSETS + np.array([3.0, 1.0 + shift, 1]))]  # fmt: skip
            f.add(Message(dev, t, "body12", dets))
        frame = f.step(t)
        assert len(frame.bodies) == 2
        ids.append(tuple(b.id for b in frame.bodies))
        assert np.allclose(frame.bodies[0].keypoints_m, _OFFSETS + np.array([0.3 * t, 0, 1]))
    assert set(ids) == {(1, 2)}


def test_a_jump_beyond_the_non_assignment_cost_starts_a_new_track() -> None:
    f = BeFineFuser(config={"non_assignment_cost_m": 0.2})
    f.add(Message("a", 0.0, "body12", [Detection(_OFFSETS.copy())]))
    assert [b.id for b in f.step(0.0).bodies] == [1]
    f.add(Message("a", 0.033, "body12", [Detection(_OFFSETS + np.array([1.0, 0, 0]))]))
    assert [b.id for b in f.step(0.033).bodies] == [2]
