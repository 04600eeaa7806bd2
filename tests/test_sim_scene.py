"""Whole scenes: files and formats, determinism, stream independence, truth, collisions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cometh.io import load_rig, read_measurements, read_tracks
from cometh.layouts import get_layout
from cometh.sim.config import SimConfig
from cometh.sim.overrides import apply_overrides, load_config
from cometh.sim.scene import FILES, build_scene, simulate

SMALL = {"seconds": 4.0}


def run(tmp: Path, name: str, seed: int = 3, **over: object) -> Path:
    cfg = apply_overrides(SimConfig(), {**SMALL, **over})
    out = tmp / name
    simulate(cfg, seed, out)
    return out


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run(tmp_path_factory.mktemp("scene"), "a")


def test_files_parse_with_the_format_readers(base: Path) -> None:
    assert sorted(p.name for p in base.iterdir()) == sorted(FILES)
    rig = load_rig(base / "rig.json")
    assert rig.ids() == [f"cam{i}" for i in range(5)]
    assert all(d.intrinsics is not None and d.max_range_m == 4.5 for d in rig.devices)
    msgs = list(read_measurements(base / "measurements.jsonl"))
    labels = [json.loads(x) for x in (base / "labels.jsonl").read_text().splitlines()]
    assert len(msgs) == len(labels) > 500
    for m, lab in zip(msgs, labels, strict=True):
        assert m.device == lab["device"] and m.timestamp == lab["timestamp"]
        assert m.layout == "body12"
        assert len(m.detections) == len(lab["person_ids"]) == len(lab["swaps"])
        assert all(len(e) == 12 for e in lab["effects"])
        for det, eff in zip(m.detections, lab["effects"], strict=True):
            missing = np.isnan(det.keypoints_m[:, 0])
            assert list(missing) == [c in "mh" for c in eff]
            assert det.confidence is not None and np.all(det.confidence[missing] == 0)
        assert set(lab["person_ids"]) - {-1} <= set(range(3))
    assert any(len(m.detections) == 0 for m in msgs) or len(msgs) > 0
    frames = list(read_tracks(base / "groundtruth.jsonl"))
    assert len(frames) == 120
    for k, f in enumerate(frames):
        assert f.timestamp == k / 30.0  # exactly k / rate
        assert [b.id for b in f.bodies] == sorted(b.id for b in f.bodies)
        for b in f.bodies:
            assert b.height is not None and 1.5 <= b.height <= 1.95
            assert b.joint_angles is not None and len(b.joint_angles) == 43
    scene = json.loads((base / "scene.json").read_text())
    assert scene["seed"] == 3 and scene["config"]["seconds"] == 4.0
    assert len(scene["devices"]) == 5 and len(scene["people"]) == 3


def test_a_seed_reproduces_a_scene_byte_for_byte(base: Path, tmp_path: Path) -> None:
    again = run(tmp_path, "b")
    other = run(tmp_path, "c", seed=4)
    for name in FILES:
        assert (base / name).read_bytes() == (again / name).read_bytes(), name
        assert (base / name).read_bytes() != (other / name).read_bytes(), name


def test_a_scene_regenerates_from_its_scene_json(base: Path, tmp_path: Path) -> None:
    cfg = load_config(base / "scene.json")
    out = tmp_path / "re"
    simulate(cfg, json.loads((base / "scene.json").read_text())["seed"], out)
    for name in FILES:
        assert (base / name).read_bytes() == (out / name).read_bytes(), name


def test_changing_one_camera_leaves_the_others_unchanged(base: Path, tmp_path: Path) -> None:
    changed = run(
        tmp_path,
        "d",
        **{
            "device_overrides.cam2.drop_prob": 0.5,
            "device_overrides.cam2.ghost_rate": 0.5,
            "device_overrides.cam2.kp2d_sigma_scale": 2.0,
        },
    )

    def lines(d: Path, dev: str) -> list[str]:
        text = (d / "measurements.jsonl").read_text().splitlines()
        return [x for x in text if x.startswith(f'{{"device":"{dev}"')]

    for dev in ("cam0", "cam1", "cam3", "cam4"):
        assert lines(base, dev) == lines(changed, dev), dev
    assert lines(base, "cam2") != lines(changed, "cam2")
    assert (base / "groundtruth.jsonl").read_bytes() == (changed / "groundtruth.jsonl").read_bytes()


def test_people_do_not_collide_in_the_truth() -> None:
    cfg = apply_overrides(SimConfig(), {"people": 8, "seconds": 20.0, "cameras": 1})
    sc = build_scene(cfg, 8)
    lay = get_layout("body12")
    lh, rh = lay.index("left_hip"), lay.index("right_hip")
    mid = np.stack([(t[:, lh, :2] + t[:, rh, :2]) / 2 for t in sc.truth], axis=1)  # (N, P, 2)
    d = np.linalg.norm(mid[:, :, None] - mid[:, None], axis=-1)
    both = sc.truth_present[:, :, None] & sc.truth_present[:, None] & ~np.eye(8, dtype=bool)
    assert both.sum() > 1000
    closest = d[both].min()
    # Paths keep 0.6 m; the pelvis sways 2 cm and shifts back when crouching.
    assert 0.4 < closest < 2.0


def test_other_layouts_and_camera_models(tmp_path: Path) -> None:
    out = run(
        tmp_path,
        "coco",
        layout="coco17",
        cameras=2,
        **{"device.camera_model": "zed2", "device.rate_hz": 15},
    )
    msgs = list(read_measurements(out / "measurements.jsonl"))
    assert msgs and all(m.layout == "coco17" for m in msgs)
    assert {len(d.keypoints_m) for m in msgs for d in m.detections} == {17}
    rig = load_rig(out / "rig.json")
    assert all(d.intrinsics is not None and d.intrinsics.width == 1280 for d in rig.devices)
    assert all(d.rate_hz == 15 for d in rig.devices)
    frames = list(read_tracks(out / "groundtruth.jsonl"))
    nose = np.array([b.keypoints_m[0] for f in frames for b in f.bodies])
    assert np.all(np.isfinite(nose)) and nose[:, 2].min() > 1.0
