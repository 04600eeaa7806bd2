"""The raw per-device output (the "3D HPE" row of the paper's table 2).

No fusion and no identities: at each tick every detection of every message synchronised
there (the latest of each device in the Δ window, each message used once) is output as
it came, under an id never used before, so association scores (AssA, HOTA) mean nothing
for it and the benchmark reports only LocA and DetA.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cometh.baselines.base import QueuedFuser, RigLike, config_from_any
from cometh.io import Body, Frame

__all__ = ["RawConfig", "RawFuser"]


@dataclass(frozen=True)
class RawConfig:
    """Constants of :class:`RawFuser`: output layout, window Δ (s), minimum keypoints."""

    layout: str = "body12"
    window_s: float = 0.07
    min_keypoints: int = 1

    @classmethod
    def from_any(cls, config: RawConfig | Mapping[str, Any] | None) -> RawConfig:
        """The config itself, one built from a dict of fields, or the defaults."""
        return config_from_any(cls, config)


class RawFuser(QueuedFuser):
    """Pass every synchronised detection through with a fresh id.

    Args:
        rig: the devices, or ``None``.
        config: a :class:`RawConfig`, a dict of its fields, or ``None``.
    """

    def __init__(
        self, rig: RigLike = None, config: RawConfig | Mapping[str, Any] | None = None
    ) -> None:
        self.config = RawConfig.from_any(config)
        c = self.config
        super().__init__(rig, c.window_s, c.layout, c.min_keypoints)
        self._next_id = 1

    def step(self, t: float) -> Frame:
        """Every detection synchronised at ``t``, each a body with a new id."""
        ready = self._begin_tick(t)
        if ready is None:
            return self._last_frame
        bodies = []
        for msg in ready:
            for kp in self.detections(msg):
                bodies.append(Body(self._next_id, np.array(kp)))
                self._next_id += 1
        self._last_frame = Frame(t, self.layout.name, bodies)
        return self._last_frame
