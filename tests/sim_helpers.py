"""Shared helpers of the simulator tests."""

from __future__ import annotations

import numpy as np

from cometh.layouts import get_layout
from cometh.sim import Scene
from cometh.sim.detector import DeviceOutput


def truth_of(scene: Scene, out: DeviceOutput) -> np.ndarray:
    """Exact true keypoints (n, K, 3) of each detection at its true capture time."""
    K = len(get_layout(scene.config.layout))
    tt = out.schedule.true_time_s[out.frame]
    res = np.full(out.keypoints_m.shape, np.nan)
    for p, m in enumerate(scene.motions):
        sel = out.person == p
        if sel.any():
            res[sel] = m.sample(tt[sel]).positions_m[:, :K]
    return res
