"""The simulated room and cameras: placement, camera models, projection, calibration error."""

from __future__ import annotations

import numpy as np
import pytest

from cometh.sim.config import SimConfig
from cometh.sim.overrides import apply_overrides
from cometh.sim.rig import (
    CAMERA_MODELS,
    background_depth,
    get_camera_model,
    place_cameras,
    rotation_vector,
)


@pytest.mark.parametrize("m", [1, 2, 5, 10])
def test_cameras_on_the_walls_2_to_2_5_m_high_looking_inward(m: int) -> None:
    cfg = apply_overrides(SimConfig(), {"cameras": m})
    cams = place_cameras(cfg, seed=3)
    assert [c.id for c in cams] == [f"cam{i}" for i in range(m)]
    for c in cams:
        assert 2.0 <= c.position_m[2] <= 2.5
        assert np.all(np.abs(c.position_m[:2]) <= 3.0)
        assert max(abs(c.position_m[0]), abs(c.position_m[1])) > 2.5  # at a wall
        R = c.R_world_camera
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        proj = c.project(np.array([[0.0, 0.0, 1.0]]))  # room centre at mid height
        assert c.in_image(proj.uv)[0] and proj.depth[0] > 2.0
        assert R[2, 0] == pytest.approx(0.0, abs=0.06)  # image x about horizontal (no roll)


def test_camera_models_match_kinect_v2_and_zed2() -> None:
    k = get_camera_model("kinect_v2")
    hfov = np.degrees(2 * np.arctan(k.width / 2 / k.fx))
    assert 83 < hfov < 85.5  # colour camera 84.1 deg
    assert (k.min_depth_m, k.max_depth_m) == (0.5, 4.5)
    assert k.depth_sigma(np.array([4.0]))[0] > 4 * k.depth_sigma(np.array([1.0]))[0]
    z = get_camera_model("zed2")
    assert 95 < np.degrees(2 * np.arctan(z.width / 2 / z.fx)) < 110
    assert set(CAMERA_MODELS) == {"kinect_v2", "zed2"}
    cfg = apply_overrides(SimConfig(), {"device.camera_model": "kinect_v2,zed2"})
    assert [c.model.name for c in place_cameras(cfg, 0)] == ["kinect_v2", "zed2"] * 2 + [
        "kinect_v2"
    ]


def test_projection_and_back_projection_are_inverse_without_calibration_error() -> None:
    cfg = apply_overrides(
        SimConfig(), {"device.calib_rotation_sd_deg": 0, "device.calib_translation_sd_m": 0}
    )
    cam = place_cameras(cfg, 1)[0]
    rng = np.random.default_rng(0)
    pts = rng.uniform([-2, -2, 0], [2, 2, 2], (50, 3))
    proj = cam.project(pts)
    assert np.allclose(cam.backproject(proj.uv, proj.depth), pts, atol=1e-9)
    dev = cam.to_device()  # rig.json entry: the nominal pose, rounded
    assert np.allclose(dev.position_m, cam.position_m, atol=1e-6)
    assert np.allclose(dev.to_camera(pts), cam.to_camera(pts), atol=1e-5)


def test_calibration_error_has_the_configured_size() -> None:
    cfg = apply_overrides(
        SimConfig(),
        {"cameras": 10, "device.calib_rotation_sd_deg": 1.0, "device.calib_translation_sd_m": 0.02},
    )
    angles, shifts = [], []
    for seed in range(12):
        for c in place_cameras(cfg, seed):
            d = c.R_world_camera.T @ c.nominal_R_world_camera
            angles.append(np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1, 1))))
            shifts.append(c.nominal_position_m - c.position_m)
    rms_axis = np.sqrt(np.mean(np.square(angles)) / 3)  # per-axis SD of the rotation vector
    assert rms_axis == pytest.approx(1.0, rel=0.2)
    assert np.std(np.array(shifts)) == pytest.approx(0.02, rel=0.2)
    assert np.allclose(rotation_vector(np.zeros(3)), np.eye(3))


def test_background_depth_sees_floor_and_walls() -> None:
    cfg = apply_overrides(
        SimConfig(), {"device.calib_rotation_sd_deg": 0, "device.calib_translation_sd_m": 0}
    )
    cam = place_cameras(cfg, 2)[0]
    floor_pt = np.array([[0.5, -0.3, 0.0]])
    proj = cam.project(floor_pt)
    z = background_depth(cam, proj.uv, cfg.room)
    assert z[0] == pytest.approx(proj.depth[0], rel=1e-9)  # nothing between camera and floor
    up = np.array([[cam.model.cx, 0.0]])  # top of the image: a wall or the ceiling, farther
    assert np.isfinite(background_depth(cam, up, cfg.room)[0])
