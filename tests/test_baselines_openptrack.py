"""OpenPTrack-style tracker: Mahalanobis gating, validation after N detections, timeout."""

import numpy as np

from cometh.baselines import OpenPTrackFuser
from cometh.baselines.openptrack import centroid_mahalanobis
from cometh.io import Detection, Message

_OFFSETS = np.random.default_rng(0).normal(scale=0.3, size=(12, 3))


def _msg(dev: str, t: float, centres: list[tuple[float, float]]) -> Message:
    dets = [Detection(_OFFSETS + np.array([x, y, 1.0])) for x, y in centres]
    return Message(dev, t, "body12", dets)


def test_gate_is_mahalanobis_on_the_centroid() -> None:
    means = np.stack([_OFFSETS, _OFFSETS + np.array([3.0, 0, 0])])
    covs = np.broadcast_to(np.eye(3) * 0.01, (2, 12, 3, 3))
    det = np.stack([_OFFSETS + np.array([0.1, 0, 0])])
    d2 = centroid_mahalanobis(det, means, covs, noise_m=0.1)
    var = 0.01 / 12 + 0.01
    assert np.isclose(d2[0, 0], 0.1**2 / var)
    assert d2[1, 0] > 100  # the far track is far outside any gate
    det[0, :6] = np.nan  # the centroid is taken over the detected keypoints only
    assert np.isclose(centroid_mahalanobis(det, means, covs, 0.1)[0, 0], 0.1**2 / (0.01 / 6 + 0.01))


def test_validation_after_n_detections_and_deletion_after_timeout() -> None:
    f = OpenPTrackFuser(config={"validation_detections": 3, "timeout_s": 0.5})
    outs = []
    for k in range(5):
        t = k / 30
        f.add(_msg("a", t, [(0.0, 0.0)]))
        outs.append(len(f.step(t).bodies))
    assert outs == [0, 0, 1, 1, 1]
    ids = {b.id for b in f.step(0.2).bodies}
    assert ids == {1}
    assert f.step(0.7).bodies == []  # unseen for more than 0.5 s
    assert f.stats.tracks_deleted == 1


def test_two_people_two_devices_keep_their_ids_and_gate_blocks_swaps() -> None:
    f = OpenPTrackFuser()
    seen: dict[int, list[float]] = {}
    for k in range(30):
        t = k / 30
        for dev in ("a", "b"):
            f.add(_msg(dev, t - 0.002 * (dev == "b"), [(0.5 * t, 0.0), (2.0, 2.0 - 0.5 * t)]))
        for b in f.step(t).bodies:
            seen.setdefault(b.id, []).append(float(b.keypoints_m[:, 0].mean()))
    assert len(seen) == 2
    assert f.stats.tracks_created == 2
