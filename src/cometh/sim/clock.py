"""Device timing: capture times, device clocks, latency, network delay and drops.

For device d with rate ``r``:

- true capture times ``t_k = phase + k / r + j_k``, ``phase ~ U[0, 1/r)``, jitter
  ``j_k ~ N(0, capture_jitter_sd_s)`` clipped to +-0.4 frame, for ``0 <= t_k < duration``;
- device timestamp ``t_k + offset + drift * t_k``: the device's clock has a constant
  offset ``~ N(0, clock_offset_sd_s)`` and a rate error ``~ N(0, clock_drift_sd_ppm)``;
- processing: frames are processed one after another, each taking
  ``N(processing_latency_s, processing_latency_sd_s)`` (>= 0); a frame captured while
  the device is busy waits, unless a newer frame arrives first: then it is skipped (the
  device always works on the newest frame, so a device slower than its camera runs at
  its own pace instead of piling up latency);
- network: a log-normal delay of median ``network_delay_median_s`` and shape
  ``network_delay_sigma``; one device's messages arrive in order (one TCP/MQTT stream),
  messages of different devices interleave by arrival time;
- drops: each message is lost with probability ``drop_prob``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.sim.config import DeviceConfig

__all__ = ["ClockParams", "Schedule", "draw_clock", "schedule"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ClockParams:
    """A device's timing constants.

    Attributes:
        rate_hz: nominal frame rate.
        phase_s: time of the first frame slot (true clock).
        offset_s: device clock minus true clock at t = 0.
        drift_ppm: device clock rate error (parts per million).
    """

    rate_hz: float
    phase_s: float
    offset_s: float
    drift_ppm: float


@dataclass(frozen=True)
class Schedule:
    """Every frame a device captures (arrays (F,), seconds).

    Attributes:
        true_time_s: true capture times, increasing.
        timestamp_s: the device's timestamps (its clock).
        arrival_s: arrival times at the fuser (true clock), non-decreasing.
        dropped: messages lost on the network.
        skipped: frames the device had no time to process (never sent).
        params: the clock constants.
    """

    true_time_s: FloatArray
    timestamp_s: FloatArray
    arrival_s: FloatArray
    dropped: NDArray[np.bool_]
    skipped: NDArray[np.bool_]
    params: ClockParams


def draw_clock(device: DeviceConfig, rate_hz: float, rng: np.random.Generator) -> ClockParams:
    """Draw a device's phase, clock offset and drift."""
    u, n_off, n_drift = rng.random(), rng.standard_normal(), rng.standard_normal()
    return ClockParams(
        rate_hz=float(rate_hz),
        phase_s=float(u / rate_hz),
        offset_s=float(device.clock_offset_sd_s * n_off),
        drift_ppm=float(device.clock_drift_sd_ppm * n_drift),
    )


def schedule(
    params: ClockParams, device: DeviceConfig, duration_s: float, rng: np.random.Generator
) -> Schedule:
    """The capture, timestamp and arrival times of one device over ``[0, duration_s)``."""
    period = 1.0 / params.rate_hz
    n = max(0, int(np.ceil((duration_s - params.phase_s) * params.rate_hz)))
    k = np.arange(n)
    jitter = np.clip(
        device.capture_jitter_sd_s * rng.standard_normal(n), -0.4 * period, 0.4 * period
    )
    proc = np.maximum(
        0.0, device.processing_latency_s + device.processing_latency_sd_s * rng.standard_normal(n)
    )
    net = device.network_delay_median_s * np.exp(
        device.network_delay_sigma * rng.standard_normal(n)
    )
    dropped = rng.random(n) < device.drop_prob
    t = params.phase_s + k * period + jitter
    keep = (t >= 0.0) & (t < duration_s)
    t, proc, net, dropped = t[keep], proc[keep], net[keep], dropped[keep]
    stamp = t + params.offset_s + params.drift_ppm * 1e-6 * t
    done = np.full_like(t, np.nan)
    skipped = np.zeros(t.size, dtype=bool)
    free_at = -np.inf
    for i in range(t.size):  # one frame at a time, always the newest waiting one
        start = max(free_at, float(t[i]))
        if i + 1 < t.size and t[i + 1] <= start:
            skipped[i] = True
            continue
        free_at = start + float(proc[i])
        done[i] = free_at
    arrival = done + net
    sent = ~skipped
    arrival[sent] = np.maximum.accumulate(arrival[sent])  # in order on one connection
    return Schedule(t, stamp, arrival, dropped & sent, skipped, params)
