"""Simulated appearance descriptors: a clothing colour histogram per person.

When ``device.descriptor_dim`` = D > 0, every detection carries a ``descriptor``
(docs/formats.md): a D-bin hue histogram of what the camera sees of the person.

**A person's appearance** is fixed for the scene and drawn from the person's own stream
``("person", i, "appearance")`` (so it is the same on every camera and does not depend
on any other setting): two garments (top and bottom), each a hue ``h ~ U[0, 1)`` on the
colour circle spread over neighbouring bins by a wrapped Gaussian of width
``w ~ U(0.5, 1.5)`` bins, covering fractions ``a`` and ``1 − a`` of the body
(``a ~ U(0.4, 0.7)``), over a floor of 2 % of the mass spread evenly (skin, background
pixels). The histogram ``p`` sums to 1.

**A detection's descriptor** is that histogram seen under changing light, pose and
occlusion: with ``p̂ = p / ‖p‖₂``,

    q = max(p̂ + σ n / √D, 0),    n ~ N(0, I_D),    σ = σ₀ (1 + c u),

normalised to sum 1, where σ₀ is ``descriptor_noise_sd``, c ``descriptor_occlusion_factor``
and u the fraction of the person's keypoints the camera does not see (hidden or out of
view). Before clipping, ``cos(q, p) ≈ 1 / √(1 + σ²)``. The noise comes from the device's
stream ``("device", k, "appearance")``; a ghost gets a random appearance of its own from
``("device", k, "ghost_appearance")``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cometh.sim.processes import rng_for

__all__ = ["observe_appearance", "person_appearance", "random_appearance"]

FloatArray = NDArray[np.float64]

_FLOOR = 0.02
"""Share of the histogram spread evenly over every bin."""


def _histogram(rng: np.random.Generator, dim: int) -> FloatArray:
    """One random two-garment hue histogram of ``dim`` bins, summing to 1."""
    bins = np.arange(dim, dtype=float)
    hues = rng.random(2) * dim  # in bins
    widths = rng.uniform(0.5, 1.5, 2)
    top = rng.uniform(0.4, 0.7)
    out = np.full(dim, _FLOOR / dim)
    for hue, width, share in zip(hues, widths, (top, 1.0 - top), strict=True):
        d = np.abs(bins - hue)
        d = np.minimum(d, dim - d)  # distance around the colour circle
        bump = np.exp(-0.5 * (d / width) ** 2)
        out += (1.0 - _FLOOR) * share * bump / bump.sum()
    return out / out.sum()


def person_appearance(seed: int, person: int, dim: int) -> FloatArray:
    """The fixed (D,) hue histogram of person index ``person`` of scene ``seed``."""
    if dim < 1:
        raise ValueError(f"descriptor dim must be >= 1, got {dim}")
    return _histogram(rng_for(seed, "person", person, "appearance"), dim)


def random_appearance(rng: np.random.Generator, n: int, dim: int) -> FloatArray:
    """(n, D) independent random histograms (ghosts)."""
    if dim < 1:
        raise ValueError(f"descriptor dim must be >= 1, got {dim}")
    return np.array([_histogram(rng, dim) for _ in range(n)]).reshape(n, dim)


def observe_appearance(
    base: FloatArray,
    unseen: FloatArray,
    noise_sd: float,
    occlusion_factor: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Noisy observations of histograms (module docstring).

    Args:
        base: (n, D) the true histograms of the detected people.
        unseen: (n,) fraction in [0, 1] of each person's keypoints the camera does not see.
        noise_sd: σ₀, noise relative to the descriptor's L2 length.
        occlusion_factor: c, growth of σ with ``unseen``.
        rng: random source (n × D normal draws, whatever the parameters).

    Returns:
        (n, D) non-negative histograms, each summing to 1.
    """
    n, dim = base.shape
    noise = rng.standard_normal((n, dim))
    unit = base / np.linalg.norm(base, axis=1, keepdims=True)
    sigma = noise_sd * (1.0 + occlusion_factor * np.clip(unseen, 0.0, 1.0))
    q = np.maximum(unit + sigma[:, None] * noise / np.sqrt(dim), 0.0)
    total = q.sum(axis=1, keepdims=True)
    empty = total[:, 0] <= 0.0  # every bin clipped (huge noise): fall back to flat
    q[empty] = 1.0
    total[empty] = dim
    return np.asarray(q / total, dtype=float)
