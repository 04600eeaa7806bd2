"""Simulated appearance descriptors: per-person histograms, noise, ghosts, determinism."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cometh.fusion.appearance import cosine_matrix
from cometh.io import read_measurements
from cometh.sim.appearance import observe_appearance, person_appearance, random_appearance
from cometh.sim.config import preset
from cometh.sim.overrides import apply_overrides
from cometh.sim.processes import rng_for
from cometh.sim.scene import Scene, build_scene, write_scene

BASE = {"people": 3, "seconds": 4.0, "cameras": 3}


def make(over: dict[str, Any] | None = None, seed: int = 2) -> Scene:
    cfg = apply_overrides(preset("panoptic"), {**BASE, **(over or {})})
    return build_scene(cfg, seed)


def _pooled(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Every detection's descriptor (n, D) and true person (-1 ghost), all devices."""
    desc = np.concatenate([o.descriptors for o in scene.outputs])
    person = np.concatenate([o.person for o in scene.outputs])
    return desc, person


def test_a_person_has_one_histogram_from_its_own_stream() -> None:
    a = person_appearance(5, 0, 16)
    np.testing.assert_array_equal(a, person_appearance(5, 0, 16))
    assert a.shape == (16,) and (a > 0).all() and a.sum() == pytest.approx(1.0)
    assert not np.allclose(a, person_appearance(5, 1, 16))  # another person
    assert not np.allclose(a, person_appearance(6, 0, 16))  # another scene
    g = random_appearance(np.random.default_rng(0), 4, 8)
    assert g.shape == (4, 8) and np.allclose(g.sum(axis=1), 1.0)
    assert random_appearance(np.random.default_rng(0), 0, 8).shape == (0, 8)
    with pytest.raises(ValueError, match="dim must be >= 1"):
        person_appearance(5, 0, 0)


def test_noise_has_the_documented_size_and_grows_with_occlusion() -> None:
    dim, n, sd = 64, 4000, 0.3
    base = np.tile(np.linspace(1.0, 2.0, dim), (n, 1))  # far from 0: no clipping
    rng = rng_for(0, "test")
    clear = observe_appearance(base, np.zeros(n), sd, 2.0, rng)
    hidden = observe_appearance(base, np.full(n, 0.5), sd, 2.0, rng)
    assert np.allclose(clear.sum(axis=1), 1.0) and (clear >= 0).all()
    cos_clear = cosine_matrix(clear, base[:1])[:, 0].mean()
    cos_hidden = cosine_matrix(hidden, base[:1])[:, 0].mean()
    assert cos_clear == pytest.approx(1 / np.sqrt(1 + sd**2), abs=0.01)
    assert cos_hidden == pytest.approx(1 / np.sqrt(1 + (2 * sd) ** 2), abs=0.02)
    exact = observe_appearance(base[:3], np.zeros(3), 0.0, 2.0, rng)
    np.testing.assert_allclose(exact, base[:3] / base[:3].sum(axis=1, keepdims=True))


def test_off_by_default_and_turning_it_on_changes_nothing_else(tmp_path: Path) -> None:
    off, on = make(), make({"device.descriptor_dim": 12})
    for a, b in zip(off.outputs, on.outputs, strict=True):
        assert a.descriptors.shape == (a.person.size, 0)
        assert b.descriptors.shape == (b.person.size, 12)
        np.testing.assert_array_equal(a.keypoints_m, b.keypoints_m)
        np.testing.assert_array_equal(a.person, b.person)
        np.testing.assert_array_equal(a.confidence, b.confidence)
    write_scene(off, tmp_path / "off")
    write_scene(on, tmp_path / "on")
    assert b"descriptor" not in (tmp_path / "off" / "measurements.jsonl").read_bytes()
    for name in ("labels.jsonl", "groundtruth.jsonl"):
        assert (tmp_path / "off" / name).read_bytes() == (tmp_path / "on" / name).read_bytes()
    # what the file holds is what the devices produced (rounded), for every sent frame
    msgs = list(read_measurements(tmp_path / "on" / "measurements.jsonl"))
    for out in on.outputs:
        sch = out.schedule
        sent = (~sch.dropped & ~sch.skipped)[out.frame]
        want = np.round(out.descriptors[sent], 6)
        got = [d.descriptor for m in msgs if m.device == out.camera.id for d in m.detections]
        assert all(g is not None and g.shape == (12,) for g in got)
        rows = np.array(got)
        assert rows.shape == want.shape and len(rows) > 20
        np.testing.assert_array_equal(
            rows[np.lexsort(rows.T[::-1])], want[np.lexsort(want.T[::-1])]
        )


def test_same_seed_same_descriptors_other_seed_other() -> None:
    over = {"device.descriptor_dim": 8}
    a, b, c = make(over), make(over), make(over, seed=3)
    for x, y in zip(a.outputs, b.outputs, strict=True):
        np.testing.assert_array_equal(x.descriptors, y.descriptors)
    assert not np.array_equal(_pooled(a)[0][:5], _pooled(c)[0][:5])


def test_a_persons_descriptors_are_more_alike_than_two_peoples() -> None:
    scene = make({"device.descriptor_dim": 16})
    desc, person = _pooled(scene)
    real = person >= 0
    assert real.sum() > 100
    cos = cosine_matrix(desc[real], desc[real])
    p = person[real]
    same = p[:, None] == p[None, :]
    off_diag = ~np.eye(p.size, dtype=bool)
    within, between = cos[same & off_diag], cos[~same]
    assert within.mean() > between.mean() + 0.3, (within.mean(), between.mean())
    # every person's mean descriptor is nearest to its own detections
    ids = np.unique(p)
    means = np.array([desc[real][p == i].mean(axis=0) for i in ids])
    nearest = ids[np.argmax(cosine_matrix(desc[real], means), axis=1)]
    assert (nearest == p).mean() > 0.9
    # the same person looks alike on different cameras
    cam = np.concatenate([np.full(o.person.size, k) for k, o in enumerate(scene.outputs)])[real]
    cross = same & (cam[:, None] != cam[None, :])
    assert cos[cross].mean() > between.mean() + 0.3


def test_ghosts_get_random_descriptors() -> None:
    scene = make({"device.descriptor_dim": 16, "device.ghost_rate": 0.5})
    desc, person = _pooled(scene)
    ghosts = desc[person < 0]
    assert len(ghosts) > 10
    assert np.allclose(ghosts.sum(axis=1), 1.0)
    cos = cosine_matrix(ghosts, ghosts)
    # ghost descriptors are drawn one per detection: not one shared appearance
    assert cos[~np.eye(len(ghosts), dtype=bool)].mean() < 0.7
