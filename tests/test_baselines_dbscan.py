"""DBSCAN grouping and the BeFine skeleton distance."""

import numpy as np

from cometh.baselines.befine import fuse_clusters, skeleton_distances
from cometh.baselines.dbscan import dbscan, euclidean_distances


def test_two_groups_and_noise() -> None:
    pts = np.array([[0, 0], [0.1, 0], [0, 0.1], [5, 5], [5.1, 5], [10, 0]], dtype=float)
    cl = dbscan(euclidean_distances(pts), eps=0.2, min_samples=2)
    assert cl.n_clusters == 2
    assert list(cl.labels) == [0, 0, 0, 1, 1, -1]
    assert [m.tolist() for m in cl.members()] == [[0, 1, 2], [3, 4]]


def test_min_samples_one_is_single_link_without_noise() -> None:
    pts = np.array([[0.0], [0.15], [0.3], [2.0]])
    cl = dbscan(euclidean_distances(pts), eps=0.2, min_samples=1)
    assert list(cl.labels) == [0, 0, 0, 1]  # chained through 0.15
    assert cl.core.all()


def test_border_point_does_not_extend_a_cluster() -> None:
    pts = np.array([[0.0], [0.05], [0.1], [0.15], [0.33], [0.5]])
    cl = dbscan(euclidean_distances(pts), eps=0.2, min_samples=4)
    assert list(cl.labels) == [0, 0, 0, 0, 0, -1]  # 0.33 is a border point, 0.5 is noise
    assert not cl.core[4]


def test_infinite_distance_never_links_and_empty_input() -> None:
    d = np.array([[0.0, np.inf], [np.inf, 0.0]])
    assert dbscan(d, eps=1.0).n_clusters == 2
    assert dbscan(np.zeros((0, 0)), eps=1.0).n_clusters == 0


def test_skeleton_distance_uses_common_keypoints_and_fusion_means() -> None:
    a = np.zeros((3, 3))
    b = a + np.array([0.1, 0, 0])
    b[0] = np.nan
    c = np.full((3, 3), np.nan)
    d = skeleton_distances(np.stack([a, b, c]))
    assert np.isclose(d[0, 1], 0.1) and np.isinf(d[0, 2]) and d[2, 2] == 0
    fused = fuse_clusters(np.stack([a, b]), np.array([0, 0]), 1)
    assert np.allclose(fused[0, 0], 0.0) and np.allclose(fused[0, 1], [0.05, 0, 0])
