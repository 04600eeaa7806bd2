"""Motion-capture clips: the generic CSV loader and placing a clip in a scene."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cometh.errors import ConfigError
from cometh.layouts import get_layout
from cometh.sim.config import SimConfig
from cometh.sim.mocap import MocapFormat, MocapMotion, load_mocap_csv
from cometh.sim.overrides import apply_overrides
from cometh.sim.scene import build_scene, simulate

H36M = Path(__file__).resolve().parents[2] / "shared" / "data" / "motion" / "h36m_s9_directions.csv"
needs_h36m = pytest.mark.skipif(
    not H36M.is_file(), reason=f"shared Human3.6M clip not available at {H36M}"
)


def test_generic_loader_converts_units_axes_and_names(tmp_path: Path) -> None:
    # A y-up clip in millimetres with other column and joint names, no time column.
    joints = {
        "Knee_L": (100.0, 500.0, 20.0),
        "Ankle_L": (100.0, 80.0, 0.0),
        "Wrist_R": (0, 900, 50),
    }
    cols = [f"{j}.{a}" for j in joints for a in "xyz"] + ["Elbow_Q.x", "Elbow_Q.y", "Elbow_Q.z"]
    rows = []
    for k in range(3):
        vals = [c + 10 * k for p in joints.values() for c in p] + [1, 2, 3]
        rows.append(",".join(str(v) for v in vals))
    path = tmp_path / "clip.csv"
    path.write_text(",".join(cols) + "\n" + "\n".join(rows) + "\n")
    fmt = MocapFormat(
        time_column="",
        rate_hz=100.0,
        units="mm",
        up_axis="y",
        column_pattern="{joint}.{axis}",
        joint_map={"Wrist_R": "right_wrist"},
    )
    clip = load_mocap_csv(path, fmt)
    assert set(clip.names) == {"left_knee", "left_ankle", "right_wrist"}  # Elbow_Q is unknown
    assert np.allclose(clip.times_s, [0.0, 0.01, 0.02])
    knee = clip.positions_m[0, clip.names.index("left_knee")]
    assert np.allclose(knee, [0.1, -0.02, 0.5])  # y up -> z up, mm -> m, right-handed
    assert np.allclose(
        clip.positions_m[2, clip.names.index("left_knee")] - knee, [0.02, -0.02, 0.02]
    )
    with pytest.raises(ConfigError, match="no time column"):
        load_mocap_csv(path, MocapFormat(column_pattern="{joint}.{axis}"))
    with pytest.raises(ConfigError, match="valid: cm, m, mm"):
        load_mocap_csv(path, MocapFormat(units="inch"))
    with pytest.raises(ConfigError, match="no joint maps"):
        load_mocap_csv(path, MocapFormat(time_column="", column_pattern="{joint}:{axis}"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_mocap_csv(tmp_path / "nope.csv")


@needs_h36m
def test_h36m_clip_loads_with_rigid_bones() -> None:
    clip = load_mocap_csv(H36M)
    assert clip.positions_m.shape == (2699, 16, 3)
    assert np.allclose(np.diff(clip.times_s), 0.02)
    assert {"right_hip", "left_wrist", "neck", "head", "left_foot"} <= set(clip.names)
    i, j = clip.names.index("left_hip"), clip.names.index("left_knee")
    femur = np.linalg.norm(clip.positions_m[:, i] - clip.positions_m[:, j], axis=-1)
    assert femur.mean() == pytest.approx(0.472, abs=0.005) and femur.std() < 1e-3
    assert clip.stature_m == pytest.approx(1.81, abs=0.06)
    assert np.percentile(clip.positions_m[:, clip.names.index("left_ankle"), 2], 5) < 0.1


@needs_h36m
def test_h36m_clip_is_placed_rigidly_in_the_room(tmp_path: Path) -> None:
    cfg = apply_overrides(
        SimConfig(), {"seconds": 10.0, "people": 3, "cameras": 2, "motion.files": str(H36M)}
    )
    sc = build_scene(cfg, 5)
    m = sc.motions[0]
    assert isinstance(m, MocapMotion) and m.source.startswith("mocap:")
    lay = get_layout("body12")
    truth = sc.truth[0]
    assert np.all(sc.truth_present[:, 0]) and np.all(np.isfinite(truth))
    for a, b in (("left_hip", "left_knee"), ("right_elbow", "right_wrist")):
        length = np.linalg.norm(truth[:, lay.index(a)] - truth[:, lay.index(b)], axis=-1)
        assert length.std() < 0.003  # rigid up to interpolating 50 Hz frames at 30 Hz
    assert np.all(np.abs(truth[..., :2]) < 3.0 - 0.3)  # inside the walking area
    # A rotation about z and a shift: heights unchanged, horizontal distances preserved.
    clip = m.clip
    t = sc.truth_times
    tau = m.placement.start_s + t
    src = np.stack(
        [
            np.interp(tau, clip.times_s, clip.positions_m[:, clip.names.index(n), 2])
            for n in ("left_wrist", "right_ankle")
        ],
        axis=1,
    )
    assert np.allclose(
        truth[:, [lay.index("left_wrist"), lay.index("right_ankle")], 2], src, atol=2e-5
    )
    # The procedural people keep away from the clip's performer.
    hips = [
        (x[:, lay.index("left_hip"), :2] + x[:, lay.index("right_hip"), :2]) / 2 for x in sc.truth
    ]
    for other in hips[1:]:
        d = np.linalg.norm(other - hips[0], axis=-1)
        assert np.nanmin(d) > 0.35
    out = tmp_path / "scene"
    simulate(cfg, 5, out)
    info = json.loads((out / "scene.json").read_text())["people"][0]
    assert info["clip"]["sha256"] == clip.sha256 and info["source"] == m.source


@needs_h36m
def test_long_scenes_play_the_clip_back_and_forth() -> None:
    cfg = apply_overrides(
        SimConfig(), {"seconds": 70.0, "people": 1, "cameras": 1, "motion.files": str(H36M)}
    )
    sc = build_scene(cfg, 1)
    truth = sc.truth[0]
    speed = np.linalg.norm(np.diff(truth, axis=0), axis=-1) * 30.0
    assert speed.max() < 4.0  # continuous (the clip's own hands reach 3.6 m/s)
    d = sc.motions[0].clip.duration_s
    pts = sc.motions[0].sample(np.array([d - 0.3, d + 0.3])).positions_m
    assert np.allclose(pts[0], pts[1], equal_nan=True)  # it plays backwards from the end
    assert sc.motions[0].placement.start_s == 0.0  # the clip (54 s) is shorter: from its start
