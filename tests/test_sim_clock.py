"""Device timing: per-device rates, capture jitter, clock offsets, latency, drops, order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cometh.io import read_measurements
from cometh.sim.clock import ClockParams, schedule
from cometh.sim.config import DeviceConfig, SimConfig
from cometh.sim.overrides import apply_overrides
from cometh.sim.processes import rng_for
from cometh.sim.scene import simulate


def test_schedule_rates_jitter_offset_drift_latency_and_drops() -> None:
    dev = DeviceConfig(
        capture_jitter_sd_s=0.004,
        processing_latency_s=0.05,
        processing_latency_sd_s=0.0,
        network_delay_median_s=0.01,
        network_delay_sigma=0.0,
        drop_prob=0.2,
    )
    params = ClockParams(rate_hz=15.0, phase_s=0.02, offset_s=0.3, drift_ppm=100.0)
    s = schedule(params, dev, 120.0, rng_for(0, "t"))
    assert s.true_time_s.size == 1800
    assert np.median(np.diff(s.true_time_s)) == pytest.approx(1 / 15, abs=1e-3)
    k = np.arange(s.true_time_s.size)
    resid = s.true_time_s - (0.02 + k / 15)
    assert np.std(resid) == pytest.approx(0.004, rel=0.08)
    assert np.allclose(s.timestamp_s - s.true_time_s, 0.3 + 100e-6 * s.true_time_s)
    lat = s.arrival_s - s.true_time_s
    assert np.median(lat) == pytest.approx(0.06, abs=1e-3)
    assert np.all(np.diff(s.arrival_s) >= 0)
    assert s.dropped.mean() == pytest.approx(0.2, abs=0.03)


@pytest.fixture(scope="module")
def timed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = apply_overrides(
        SimConfig(),
        {
            "people": 2,
            "seconds": 20.0,
            "cameras": 3,
            "device.rate_hz": "30,15",
            "device.capture_jitter_sd_s": 0.003,
            "device.clock_offset_sd_s": 0.05,
            "device.drop_prob": 0.1,
            "device.processing_latency_s": 0.02,
            "device_overrides.cam2.processing_latency_s": 0.1,
            "device_overrides.cam2.network_delay_sigma": 1.0,
        },
    )
    out = tmp_path_factory.mktemp("timed")
    simulate(cfg, 9, out)
    return out


def test_per_device_rates_and_jitter_as_configured(timed: Path) -> None:
    labels = [json.loads(x) for x in (timed / "labels.jsonl").read_text().splitlines()]
    scene = json.loads((timed / "scene.json").read_text())
    for dev, rate in (("cam0", 30.0), ("cam1", 15.0)):
        info = next(d for d in scene["devices"] if d["id"] == dev)
        assert info["captures"] == pytest.approx(20.0 * rate, abs=1)
        assert info["rate_hz"] == rate and info["skipped"] == 0
        tt = np.array([lab["true_time"] for lab in labels if lab["device"] == dev])
        ts = np.array([lab["timestamp"] for lab in labels if lab["device"] == dev])
        assert len(tt) == info["messages"]
        assert 1 - info["messages"] / info["captures"] == pytest.approx(0.1, abs=0.05)
        assert np.median(np.diff(tt)) == pytest.approx(1 / rate, abs=2e-3)
        k = np.round((tt - info["clock"]["phase_s"]) * rate)
        resid = tt - info["clock"]["phase_s"] - k / rate
        assert np.std(resid) == pytest.approx(0.003, rel=0.25)
        offset = info["clock"]["offset_s"] + info["clock"]["drift_ppm"] * 1e-6 * tt
        assert np.allclose(ts - tt, offset, atol=2e-6)  # the device clock, rounded to 1 us
    # A device slower than its camera (100 ms per frame at 30 Hz) skips frames: ~10 Hz.
    info = next(d for d in scene["devices"] if d["id"] == "cam2")
    assert info["captures"] == pytest.approx(600, abs=1)
    assert (info["messages"] + info["dropped"]) / 20.0 == pytest.approx(10.0, rel=0.15)


def test_arrival_order_and_latency(timed: Path) -> None:
    labels = [json.loads(x) for x in (timed / "labels.jsonl").read_text().splitlines()]
    msgs = list(read_measurements(timed / "measurements.jsonl"))
    assert [m.device for m in msgs] == [lab["device"] for lab in labels]
    arrival = np.array([lab["arrival_time"] for lab in labels])
    assert np.all(np.diff(arrival) >= 0)  # the file is in arrival order
    stamps = np.array([m.timestamp for m in msgs])
    assert np.sum(np.diff(stamps) < 0) > 20  # ... hence out of timestamp order
    for dev in ("cam0", "cam1", "cam2"):
        own = np.array([m.timestamp for m in msgs if m.device == dev])
        assert np.all(np.diff(own) > 0)  # one device's messages stay in order
    lat = {
        d: np.array(
            [lab["arrival_time"] - lab["true_time"] for lab in labels if lab["device"] == d]
        )
        for d in ("cam0", "cam2")
    }
    assert np.median(lat["cam0"]) == pytest.approx(0.023, abs=0.002)  # 20 ms + 3 ms network
    assert 0.1 < np.median(lat["cam2"]) < 0.14  # 100 ms + waiting for the device + network
    assert np.percentile(lat["cam2"], 99) > 0.15  # heavy network tail
