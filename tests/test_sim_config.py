"""Simulator configuration: presets, files, overrides, validation, documentation."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from cometh.errors import ConfigError
from cometh.sim.config import SimConfig, preset
from cometh.sim.overrides import (
    apply_overrides,
    config_from_obj,
    config_to_obj,
    device_config,
    load_config,
    parameter_table,
    parse_assignment,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "simulator.md"


def test_presets_clean_has_only_noise_and_harsh_is_worse() -> None:
    clean, pan, harsh = preset("clean"), preset("panoptic"), preset("harsh")
    assert pan == SimConfig()
    d = clean.device
    assert d.kp2d_sigma_scale > 0 and d.depth_noise_scale > 0
    for name in (
        "swap_body_prob",
        "swap_arms_prob",
        "swap_legs_prob",
        "snap_prob",
        "miss_prob",
        "ghost_rate",
        "drop_prob",
        "flying_pixel_prob",
        "calib_rotation_sd_deg",
        "capture_jitter_sd_s",
    ):
        assert getattr(d, name) == 0, name
    assert not d.occlusion and not d.surface_depth
    for name in ("swap_body_prob", "miss_prob", "ghost_rate", "drop_prob", "kp2d_sigma_scale"):
        assert getattr(harsh.device, name) > getattr(pan.device, name), name
    assert 15.0 in harsh.device.rate_hz
    with pytest.raises(ConfigError, match="absences, clean, crowd, harsh, mocap, panoptic"):
        preset("nice")


def test_overrides_coerce_types_and_validate() -> None:
    cfg = apply_overrides(
        SimConfig(),
        {
            "device.rate_hz": "30,15",
            "device.occlusion": "false",
            "people": "4",
            "room.width_m": 8,
            "device_overrides.cam1.drop_prob": "0.5",
        },
    )
    assert cfg.device.rate_hz == (30.0, 15.0)
    assert cfg.device.occlusion is False
    assert cfg.people == 4 and cfg.room.width_m == 8.0
    assert device_config(cfg, "cam1").drop_prob == 0.5
    assert device_config(cfg, "cam0").drop_prob == SimConfig().device.drop_prob
    with pytest.raises(ConfigError, match=r"device\.drop_prob"):  # lists the valid keys
        apply_overrides(SimConfig(), {"device.drop_probability": 1})
    with pytest.raises(ConfigError, match=r"outside the valid range \[0.0, 1.0\]"):
        apply_overrides(SimConfig(), {"device.drop_prob": 1.5})
    with pytest.raises(ConfigError, match="expected an integer"):
        apply_overrides(SimConfig(), {"people": "2.5"})
    with pytest.raises(ConfigError, match="unknown device 'cam9'"):
        apply_overrides(SimConfig(), {"device_overrides.cam9.drop_prob": 0.1})
    with pytest.raises(ConfigError, match="valid: kinect_v2, zed2"):
        apply_overrides(SimConfig(), {"device.camera_model": "webcam"})
    with pytest.raises(ConfigError, match="must not exceed"):
        apply_overrides(
            SimConfig(), {"population.stature_min_m": 1.9, "population.stature_max_m": 1.6}
        )
    with pytest.raises(ConfigError, match=r"cameras: 11 is outside the valid range"):
        apply_overrides(SimConfig(), {"cameras": 11})
    a = parse_assignment("a.b = 3=4")
    assert (a.key, a.value) == ("a.b", "3=4")
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        parse_assignment("novalue")


def test_json_file_precedence(tmp_path: Path) -> None:
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps({"preset": "harsh", "seconds": 7, "device": {"drop_prob": 0.4}}))
    cfg = load_config(path, None, {"seconds": 9})
    assert cfg.seconds == 9  # overrides beat the file
    assert cfg.device.drop_prob == 0.4  # the file beats the preset
    assert cfg.device.capture_jitter_sd_s == preset("harsh").device.capture_jitter_sd_s
    assert load_config(path, "clean").device.capture_jitter_sd_s == 0.0  # --preset beats file's
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.json")


def test_config_roundtrips_through_json() -> None:
    cfg = apply_overrides(preset("harsh"), {"device_overrides.cam2.rate_hz": "15", "people": 5})
    obj = json.loads(json.dumps(config_to_obj(cfg)))
    assert config_from_obj(obj, SimConfig()) == cfg
    assert config_from_obj({"config": obj}, SimConfig()) == cfg  # a scene.json


def test_every_parameter_has_a_doc_a_source_and_is_in_the_docs() -> None:
    text = DOCS.read_text(encoding="utf-8")
    table = parameter_table()
    assert len(table) > 60
    for p in table:
        assert p.doc and p.source, p.key
        assert re.search(rf"`{re.escape(p.key)}`", text), f"{p.key} missing in docs/simulator.md"
