"""A gallery of lost tracks, so that a person who comes back gets their old id.

A confirmed body that is deleted (unseen longer than the coast timeout) leaves a
:class:`LostTrack` here for ``window_s``; a new body that matches exactly one entry takes
that entry's id when it is confirmed. A wrong merge is worse than a new id, so an entry
must pass every gate and clearly beat every other entry that passes.

Gates, for a new body with signature ``s`` at world position ``p`` at time ``t``:

* alive: ``t - lost_s <= window_s``;
* reachable: ``‖p_xy − last_xy‖ <= position_slack_m + walk_speed_mps · max(0, t − last_seen_s)``
  (horizontal: z is up and a crouch or a jump must not block it);
* shape: ``shape_distance(s, entry) <= shape_gate`` (inf, too few common proportions,
  never passes);
* appearance, when both have descriptors of the same dimension:
  ``descriptor_similarity(s, entry) >= descriptor_gate``.

Score (lower is better): the shape distance ``d``; when the new body and every entry
that passed have descriptors, plus ``shape_gate · (1 − c) / (1 − descriptor_gate)`` for
cosine ``c`` (the appearance term reaches ``shape_gate`` at its own gate, so the two cues
weigh alike). Otherwise the descriptors only gate: an entry without one would gain by
having none. The best entry wins only when the runner-up's score is at least
``ambiguity_ratio · max(best, score_floor)``; ``score_floor`` (1, the mean reduced
chi-square of a true match) keeps two near-perfect scores from being told apart by noise.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError, ReidError, UnknownIdError

__all__ = [
    "Gallery",
    "LostTrack",
    "ReidMatch",
    "Signature",
    "descriptor_similarity",
    "shape_distance",
]

logger = logging.getLogger(__name__)

REASONS = ("match", "none", "ambiguous", "unreachable", "shape")


def _vector(x: object, name: str, n: int | None = None) -> NDArray[np.float64]:
    a = np.array(x, dtype=np.float64)  # a copy: the caller keeps theirs
    if a.ndim != 1 or (n is not None and a.shape[0] != n):
        want = "(n,)" if n is None else f"({n},)"
        raise ReidError(f"{name} must have shape {want}, got {a.shape}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Signature:
    """A body's shape (and optionally appearance) signature.

    Attributes:
        lengths_m: (P,) calibrated lengths of a fixed list of proportions, chosen by the
            caller (e.g. stature, trunk, hip width, ...), m; NaN = not measured.
        sd_m: (P,) their standard uncertainties, m; NaN = unknown (taken as 0: only the
            distance's floor remains, the strict choice).
        descriptor: (D,) an appearance vector (e.g. a colour histogram), stored
            L2-normalised; None = none.
    """

    lengths_m: NDArray[np.float64]
    sd_m: NDArray[np.float64]
    descriptor: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        lengths = _vector(self.lengths_m, "lengths_m")
        sd = _vector(self.sd_m, "sd_m", lengths.shape[0])
        if np.isinf(lengths).any() or (lengths[~np.isnan(lengths)] <= 0).any():
            raise ReidError("lengths_m must be positive or NaN (not measured)")
        if np.isinf(sd).any() or (sd[~np.isnan(sd)] < 0).any():
            raise ReidError("sd_m must be non-negative or NaN (unknown)")
        object.__setattr__(self, "lengths_m", lengths)
        object.__setattr__(self, "sd_m", sd)
        if self.descriptor is not None:
            d = np.array(self.descriptor, dtype=np.float64)
            if d.ndim != 1 or d.shape[0] == 0 or not np.isfinite(d).all():
                raise ReidError(f"descriptor must be a finite (D,) vector, got shape {d.shape}")
            norm = float(np.linalg.norm(d))
            if norm == 0.0:
                raise ReidError("descriptor must not be all zeros (use None for no descriptor)")
            d /= norm
            d.flags.writeable = False
            object.__setattr__(self, "descriptor", d)


def shape_distance(a: Signature, b: Signature, floor_m: float = 0.01, min_common: int = 2) -> float:
    """Reduced chi-square between two shape signatures.

    ``d = (1/|C|) Σ_{k∈C} (a_k − b_k)² / (σa_k² + σb_k² + floor_m²)`` over the set C of
    proportions measured in both (unknown σ taken as 0). For one person measured twice
    with honest σ, d is about 1; it is symmetric and non-negative. ``floor_m`` stands for
    what σ leaves out (the model's own error) and keeps d finite for σ = 0.

    Returns:
        d, or inf when fewer than ``min_common`` proportions are common.
    """
    if not (math.isfinite(floor_m) and floor_m > 0):
        raise ReidError(f"floor_m must be positive and finite, got {floor_m!r}")
    if min_common < 1:
        raise ReidError(f"min_common must be at least 1, got {min_common!r}")
    if a.lengths_m.shape != b.lengths_m.shape:
        raise ReidError(
            f"signatures of different proportions: {a.lengths_m.shape[0]} and "
            f"{b.lengths_m.shape[0]} lengths"
        )
    common = ~np.isnan(a.lengths_m) & ~np.isnan(b.lengths_m)
    if int(common.sum()) < min_common:
        return math.inf
    var = np.nan_to_num(a.sd_m[common]) ** 2 + np.nan_to_num(b.sd_m[common]) ** 2 + floor_m**2
    diff = a.lengths_m[common] - b.lengths_m[common]
    return float(np.mean(diff * diff / var))


def descriptor_similarity(a: Signature, b: Signature) -> float:
    """Cosine similarity of the descriptors, in [-1, 1]; NaN when either has none or
    their dimensions differ."""
    if a.descriptor is None or b.descriptor is None or a.descriptor.shape != b.descriptor.shape:
        return math.nan
    return float(np.clip(a.descriptor @ b.descriptor, -1.0, 1.0))


def _finite(x: float, name: str) -> float:
    v = float(x)
    if not math.isfinite(v):
        raise ReidError(f"{name} must be finite, got {x!r}")
    return v


@dataclass(frozen=True, eq=False)
class LostTrack:
    """A deleted confirmed body.

    Attributes:
        id: its track id.
        position_m: (3,) last position (pelvis or centroid), world frame, z up, m.
        velocity_mps: (3,) last velocity, m/s.
        lost_s: when it was deleted; last_seen_s: when it was last detected (<= lost_s).
        devices: ids of the devices that last saw it.
    """

    id: int
    signature: Signature
    position_m: NDArray[np.float64]
    velocity_mps: NDArray[np.float64]
    lost_s: float
    last_seen_s: float
    devices: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if isinstance(self.id, bool) or not isinstance(self.id, (int, np.integer)):
            raise ReidError(f"id must be an int, got {self.id!r}")
        if not isinstance(self.signature, Signature):
            raise ReidError(f"signature must be a Signature, got {type(self.signature).__name__}")
        for name in ("position_m", "velocity_mps"):
            v = _vector(getattr(self, name), name, 3)
            if not np.isfinite(v).all():
                raise ReidError(f"{name} must be finite, got {v.tolist()}")
            object.__setattr__(self, name, v)
        lost, seen = _finite(self.lost_s, "lost_s"), _finite(self.last_seen_s, "last_seen_s")
        if seen > lost:
            raise ReidError(f"last_seen_s ({seen}) is after lost_s ({lost})")
        object.__setattr__(self, "id", int(self.id))
        object.__setattr__(self, "lost_s", lost)
        object.__setattr__(self, "last_seen_s", seen)
        object.__setattr__(self, "devices", frozenset(self.devices))


@dataclass(frozen=True)
class ReidMatch:
    """The gallery's answer for one new body.

    Attributes:
        id: the id to take, or None.
        reason: "match"; "none" (no live entry); "unreachable" (no live entry within
            reach); "shape" (entries within reach, none whose shape, or appearance,
            passes); "ambiguous" (two or more pass, none clearly best).
        candidates: (id, score) of the entries that passed every gate, best first.
    """

    id: int | None
    reason: str
    candidates: tuple[tuple[int, float], ...] = ()


class Gallery:
    """Lost tracks, kept ``window_s`` seconds for re-identification (gates and score:
    the module's docstring)."""

    def __init__(
        self,
        window_s: float = 60.0,
        walk_speed_mps: float = 1.8,
        position_slack_m: float = 0.75,
        shape_gate: float = 4.0,
        ambiguity_ratio: float = 2.0,
        descriptor_gate: float = 0.5,
        score_floor: float = 1.0,
    ) -> None:
        checks: dict[str, tuple[float, Callable[[float], bool], str]] = {
            "window_s": (window_s, lambda v: v > 0, "positive"),
            "walk_speed_mps": (walk_speed_mps, lambda v: v >= 0, "non-negative"),
            "position_slack_m": (position_slack_m, lambda v: v >= 0, "non-negative"),
            "shape_gate": (shape_gate, lambda v: v > 0, "positive"),
            "ambiguity_ratio": (ambiguity_ratio, lambda v: v >= 1, "at least 1"),
            "descriptor_gate": (descriptor_gate, lambda v: -1 <= v < 1, "in [-1, 1)"),
            "score_floor": (score_floor, lambda v: v >= 0, "non-negative"),
        }
        for name, (v, ok, what) in checks.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"Gallery {name} must be a finite number, got {v!r}")
            if not ok(v):
                raise ConfigError(f"Gallery {name} must be {what}, got {v!r}")
        self.window_s = float(window_s)
        self.walk_speed_mps = float(walk_speed_mps)
        self.position_slack_m = float(position_slack_m)
        self.shape_gate = float(shape_gate)
        self.ambiguity_ratio = float(ambiguity_ratio)
        self.descriptor_gate = float(descriptor_gate)
        self.score_floor = float(score_floor)
        self._entries: dict[int, LostTrack] = {}

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def entries(self) -> tuple[LostTrack, ...]:
        """The entries, in the order they were added."""
        return tuple(self._entries.values())

    def add(self, entry: LostTrack) -> None:
        """Keep ``entry``; an id already held is an error (take it first)."""
        if not isinstance(entry, LostTrack):
            raise ReidError(f"expected a LostTrack, got {type(entry).__name__}")
        if entry.id in self._entries:
            raise ReidError(f"the gallery already holds id {entry.id}")
        self._entries[entry.id] = entry

    def expire(self, t_s: float) -> list[int]:
        """Drop the entries lost longer than ``window_s`` before ``t_s`` (one lost exactly
        ``window_s`` ago stays); returns their ids, in the order they were added."""
        t = _finite(t_s, "t_s")
        gone = [i for i, e in self._entries.items() if t - e.lost_s > self.window_s]
        for i in gone:
            del self._entries[i]
        if gone:
            logger.debug("re-id gallery: ids %s expired at t=%.3f s", gone, t)
        return gone

    def take(self, id: int) -> LostTrack:
        """Remove and return the entry of ``id``."""
        try:
            return self._entries.pop(id)
        except KeyError:
            held = ", ".join(str(i) for i in self._entries) or "none"
            raise UnknownIdError(f"the gallery holds no id {id!r} (it holds: {held})") from None

    def match(self, signature: Signature, position_m: NDArray[np.float64], t_s: float) -> ReidMatch:
        """The entry a new body at ``position_m`` (3,), world, m, at ``t_s`` with
        ``signature`` is, if exactly one clearly is. Changes nothing."""
        if not isinstance(signature, Signature):
            raise ReidError(f"signature must be a Signature, got {type(signature).__name__}")
        p = _vector(position_m, "position_m", 3)
        if not np.isfinite(p).all():
            raise ReidError(f"position_m must be finite, got {p.tolist()}")
        t = _finite(t_s, "t_s")
        alive = [e for e in self._entries.values() if t - e.lost_s <= self.window_s]
        if not alive:
            return ReidMatch(None, "none")
        reachable = [
            e
            for e in alive
            if float(np.hypot(*(p[:2] - e.position_m[:2])))
            <= self.position_slack_m + self.walk_speed_mps * max(0.0, t - e.last_seen_s)
        ]
        if not reachable:
            return ReidMatch(None, "unreachable")
        passed: list[tuple[LostTrack, float, float]] = []  # entry, shape distance, cosine
        for e in reachable:
            d = shape_distance(signature, e.signature)
            if not d <= self.shape_gate:  # inf never passes
                continue
            c = descriptor_similarity(signature, e.signature)
            if not math.isnan(c) and c < self.descriptor_gate:
                continue
            passed.append((e, d, c))
        if not passed:
            return ReidMatch(None, "shape")
        use_descriptor = not any(math.isnan(c) for _, _, c in passed)
        w = self.shape_gate / (1.0 - self.descriptor_gate)
        scored = sorted(
            ((e.id, d + w * (1.0 - c) if use_descriptor else d) for e, d, c in passed),
            key=lambda s: (s[1], s[0]),
        )
        candidates = tuple(scored)
        best_id, best = scored[0]
        if len(scored) > 1 and scored[1][1] < self.ambiguity_ratio * max(best, self.score_floor):
            return ReidMatch(None, "ambiguous", candidates)
        return ReidMatch(best_id, "match", candidates)
