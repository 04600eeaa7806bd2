"""Close encounters: goals that make two people pass, cross or walk side by side.

The path planner (:mod:`cometh.sim.people`) asks for an encounter between two people at
rest, ``a`` at ``A`` and ``b`` at ``B`` (floor points, m); these functions give the goals
that produce it when both then walk at their own speeds. Every goal lies in the walkable
box ``|x| <= lim`` (``lim`` (2,), m); a function returns ``None`` when the geometry does not
fit (the planner then tries another partner or a plain goal). While the encounter lasts
the planner weakens the social repulsion between the two, so the planned distance is
reached; its hard minimum separation still holds.

- **Pass** (:func:`pass_goals`): the two swap places on parallel lanes, going opposite
  ways. ``a`` walks from ``A`` to ``B + h n`` and ``b`` from ``B`` to ``A - h n`` (``n``
  the unit normal of ``AB``), two parallel lines whose distance is the lateral distance
  ``d`` at which they pass whatever their speeds: ``h = d L / sqrt(L^2 - d^2)``,
  ``L = |AB|``.
- **Cross** (:func:`cross_goals`): both walk straight through a crossing point ``C`` at
  45-135 deg, ``b`` reaching it ``delta`` later (or earlier) than ``a``. With velocities
  ``va``, ``vb`` the closest distance of two such walkers is
  ``delta |va x vb| / |va - vb|``, so ``delta`` is chosen for the drawn distance ``d``
  and ``C`` among candidate points for the arrival times ``|AC| / |va|`` and
  ``|BC| / |vb|`` to differ by ``delta`` (both start from rest: the lags cancel).
- **Side by side** (:func:`side_goals`): ``a`` first walks to a meeting point beside
  ``b`` on its own side (``b`` waits), then both walk the same stretch to a destination ``D``
  (``b``) and ``D + s n`` (``a``): parallel lines ``s`` apart, at a common speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["CrossGoals", "PassGoals", "SideGoals", "cross_goals", "pass_goals", "side_goals"]

FloatArray = NDArray[np.float64]
_MIN_PASS_M, _CROSS_RUN_M, _TIMING_TOL_S = 2.5, 1.3, 0.12


@dataclass(frozen=True)
class PassGoals:
    """Goals of a pass (2,) each, m, and the planned lateral distance (m)."""

    goal_a: FloatArray
    goal_b: FloatArray
    distance_m: float


@dataclass(frozen=True)
class CrossGoals:
    """Goals of a crossing (2,) each, the crossing point (2,) (m), the planned lag of
    ``b`` at the crossing (s, negative: ``b`` first) and the planned distance (m)."""

    goal_a: FloatArray
    goal_b: FloatArray
    crossing: FloatArray
    lag_s: float
    distance_m: float


@dataclass(frozen=True)
class SideGoals:
    """A side-by-side walk: ``meet`` (2,) where ``a`` joins ``b``; then ``a`` walks to
    ``goal_a`` and ``b`` to ``goal_b`` (2,) each, ``spacing_m`` apart (m)."""

    meet: FloatArray
    goal_a: FloatArray
    goal_b: FloatArray
    spacing_m: float


def _inside(p: FloatArray, lim: FloatArray) -> bool:
    return bool((np.abs(p) <= lim).all())


def pass_goals(
    a: FloatArray, b: FloatArray, distance_m: float, side: float, lim: FloatArray
) -> PassGoals | None:
    """Goals making ``a`` and ``b`` pass at lateral ``distance_m``; ``side`` (+-1) picks
    the lane (the other one is tried too). ``None`` if they stand closer than 2.5 m or
    no lane fits in the room."""
    ab = np.asarray(b, float) - np.asarray(a, float)
    length = float(np.hypot(*ab))
    if length < _MIN_PASS_M or distance_m >= length:
        return None
    u = ab / length
    h = distance_m * length / math.sqrt(length**2 - distance_m**2)
    for s in (side, -side):
        n = s * np.array([-u[1], u[0]])
        ga, gb = b + h * n, a - h * n
        if _inside(ga, lim) and _inside(gb, lim):
            return PassGoals(ga, gb, float(distance_m))
    return None


def cross_goals(
    a: FloatArray,
    b: FloatArray,
    speeds_mps: tuple[float, float],
    distance_m: float,
    lag_sign: float,
    candidates: FloatArray,
    lim: FloatArray,
) -> CrossGoals | None:
    """Goals making ``a`` and ``b`` (walking at ``speeds_mps``) cross within
    ``distance_m``, ``b`` lagging if ``lag_sign > 0``; the crossing point is the best of
    ``candidates`` (n, 2). ``None`` if no candidate gives an angle of 45-135 deg, runs of
    at least 1.5 m and the timing within 0.12 s."""
    va_n, vb_n = speeds_mps
    best: CrossGoals | None = None
    best_err = _TIMING_TOL_S
    for c in np.asarray(candidates, float):
        da, db = c - a, c - b
        la, lb = float(np.hypot(*da)), float(np.hypot(*db))
        if la < 1.5 or lb < 1.5:
            continue
        ea, eb = da / la, db / lb
        cos = float(ea @ eb)
        if abs(cos) > math.cos(math.radians(45.0)):
            continue
        va, vb = va_n * ea, vb_n * eb
        cross = abs(float(va[0] * vb[1] - va[1] * vb[0]))
        lag = lag_sign * distance_m * float(np.hypot(*(va - vb))) / cross
        err = abs(lb / vb_n - la / va_n - lag)
        if err >= best_err:
            continue
        ga, gb = c + _CROSS_RUN_M * ea, c + _CROSS_RUN_M * eb
        if _inside(ga, lim) and _inside(gb, lim):
            best, best_err = CrossGoals(ga, gb, c.copy(), lag, float(distance_m)), err
    return best


def side_goals(
    a: FloatArray,
    b: FloatArray,
    spacing_m: float,
    stretch_m: float,
    headings_rad: FloatArray,
    lim: FloatArray,
) -> SideGoals | None:
    """A side-by-side walk of ``stretch_m`` from ``b``'s spot, ``a`` at ``spacing_m`` on
    the side of ``b`` that faces ``a`` (so ``a`` joins without walking round ``b``); the
    heading is the first of ``headings_rad`` whose meeting point and goals fit in the
    room. ``None`` if none does."""
    to_a = np.asarray(a, float) - b
    for yaw in np.asarray(headings_rad, float):
        e = np.array([math.cos(yaw), math.sin(yaw)])
        n = np.array([-e[1], e[0]])
        n = n if float(n @ to_a) >= 0 else -n
        meet, gb = b + spacing_m * n, b + stretch_m * e
        ga = gb + spacing_m * n
        if _inside(meet, lim) and _inside(ga, lim) and _inside(gb, lim):
            return SideGoals(meet, ga, gb, float(spacing_m))
    return None
