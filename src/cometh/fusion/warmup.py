"""Loading the fuser's compiled kernels before a stream starts.

numba compiles each kernel on its first call (about 20 s in all on a fresh install) or,
once compiled, loads it from its on-disk cache (about 0.5 s in all; the figures and how
they were measured are in docs/fusion.md). Left to the stream, that cost lands on the
first ticks (measured: ~0.45 s on the first tick, ~70 ms on the next two) and on the
first use of a rare path (a QP handed to the fallback: ~40 ms, mid-stream).
:func:`warm_up` runs every kernel of a tick once beforehand: a short synthetic stream
(two devices, one person at rest, with noise) through a throwaway aggregator, then the
Python-loop IK fit that the fallback uses. The aggregator calls it when built
(``FusionConfig.warm_up``); in a process where the kernels are loaded it takes about
20 ms.
"""

from __future__ import annotations

import numpy as np

from cometh.fusion.config import FusionConfig
from cometh.fusion.ik import _fit_loop
from cometh.fusion.kernels.surface import surface_shift, surface_sums
from cometh.fusion.occlusion import reveal_hidden
from cometh.io import Detection, Message
from cometh.layouts import get_layout
from cometh.model import BodyModel
from cometh.model.batch import fk_batch

__all__ = ["warm_up"]


_RATE_HZ = 30.0


def warm_up(config: FusionConfig, template: BodyModel | None = None) -> None:
    """Run each compiled kernel of :class:`~cometh.fusion.Aggregator` once (see the
    module docstring), on a copy of ``template`` (a body of ``config``'s default height
    when ``None``); deterministic, with no effect outside its own objects."""
    from cometh.fusion.aggregator import Aggregator  # the aggregator calls this module

    # Filters that would drop the synthetic detections, and a long confirmation, relaxed:
    # the kernels depend on the types of the settings, not on their values.
    cfg = config.replace(warm_up=False, min_confidence=0.0, min_keypoints=0, confirm_hits=2)
    agg = Aggregator(rig=None, config=cfg)
    body = BodyModel(cfg.default_height_m) if template is None else template.copy()
    layout = get_layout(cfg.layout)
    truth = body.keypoints(body.configuration(position_m=[0.0, 2.0, 0.95]), layout)
    rng = np.random.default_rng(0)
    for k in range(5):  # a birth, its confirmation, rescales
        t = k / _RATE_HZ
        for device in ("warm-up-a", "warm-up-b"):
            kp = truth + rng.normal(0.0, 0.01, truth.shape)
            det = Detection(kp, np.ones(len(layout)))
            agg.add(Message(device=device, timestamp=t, layout=layout.name, detections=[det]))
        agg.step(t)
    # The fallback's path: the fit as a loop over batched kernels (QPs by the batch solver).
    lset = body.landmark_set(layout)
    q0 = body.neutral()[None]
    kin = fk_batch([body], q0, lset, jacobians=True)
    targets = kin.positions_m + 0.02
    _fit_loop([body], q0, lset, targets, np.ones((1, len(layout))), np.ones(1), kin, None,
              body.placements_m[None], "active-set", cfg.damping, cfg.ik_prior, cfg.gamma,
              cfg.velocity_limit_scale, 2, cfg.ik_tolerance_m, cfg.ik_model_stop)  # fmt: skip
    # The depth-below-the-skin and hidden-reading kernels, which the rig-less run above
    # does not reach.
    n = len(layout)
    kp, ones = np.ones((2, n, 3)), np.ones((1, n))
    owner, out = np.zeros(2, dtype=np.int64), np.empty((2, n, 3))
    surface_shift(kp, np.zeros((2, 3)), np.ones(2), np.full(n, 0.05), ones, owner, out, out.copy())
    surface_sums(kp, out, np.ones((2, n)), ones, owner, 0.25, np.empty((1, n)), np.empty((1, n)))
    seg = np.arange(min(n, 2), dtype=np.int64)
    yes = np.ones((2, n), dtype=bool)
    reveal_hidden(kp, np.zeros((2, 3)), yes[:, 0], owner, yes, kp[:1], yes[:1, 0],
                  (seg, seg[::-1].copy()), ones * 0.05, 0.1)  # fmt: skip
