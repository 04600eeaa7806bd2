"""Random streams and the bursty on/off processes of the error model.

Every random draw of the simulator comes from a generator made by :func:`rng_for`,
keyed by a path such as ``("device", 2, "noise2d")``: the child is
``SeedSequence(seed, spawn_key=key)``, exactly what ``SeedSequence.spawn`` would give
for that key, so each camera, person and effect has its own independent stream.
Changing one camera's settings, or adding a ghost, does not reshuffle another stream.

:func:`bursty` draws a two-state Markov chain whose stationary probability of being
*on* is ``p`` and whose *on* episodes last ``mean_frames`` on average: pose-estimator
mistakes (swaps, missed people) persist over several frames rather than flickering.
"""

from __future__ import annotations

import zlib

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["bursty", "rng_for", "stream_key"]


def stream_key(*path: str | int) -> tuple[int, ...]:
    """The integer spawn key of a named stream (strings hashed with CRC-32, stable)."""
    key = []
    for p in path:
        if isinstance(p, str):
            key.append(zlib.crc32(p.encode("utf-8")))
        else:
            key.append(int(p))
    return tuple(key)


def rng_for(seed: int, *path: str | int) -> np.random.Generator:
    """An independent generator for the stream ``path`` of scene ``seed``."""
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    ss = np.random.SeedSequence(int(seed), spawn_key=stream_key(*path))
    return np.random.Generator(np.random.PCG64(ss))


def bursty(
    rng: np.random.Generator, p: ArrayLike, mean_frames: float, shape: tuple[int, ...]
) -> NDArray[np.bool_]:
    """An on/off process along axis 0 with stationary on-probability ``p``.

    Args:
        rng: random source.
        p: on-probability, scalar or broadcastable to ``shape`` (may vary over frames).
        mean_frames: mean length of an *on* episode in frames; <= 1 gives independent
            Bernoulli draws.
        shape: (F, ...) frames first.

    Returns:
        (F, ...) boolean array. Uniform draws are made for every cell whatever ``p``,
        so changing ``p`` does not shift other draws.
    """
    prob = np.clip(np.broadcast_to(np.asarray(p, dtype=float), shape), 0.0, 1.0)
    u = rng.random(shape)
    if mean_frames <= 1.0 or shape[0] == 0:
        return u < prob
    off = 1.0 / mean_frames  # P(on -> off)
    with np.errstate(divide="ignore", invalid="ignore"):
        on_rate = np.where(prob < 1.0, prob * off / (1.0 - prob), 1.0)  # P(off -> on)
    on_rate = np.clip(on_rate, 0.0, 1.0)
    out = np.empty(shape, dtype=bool)
    state = u[0] < prob[0]
    out[0] = state
    for f in range(1, shape[0]):
        state = np.where(state, u[f] >= off, u[f] < on_rate[f])
        out[f] = state
    return out
