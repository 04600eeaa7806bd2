"""Compiled forward kinematics of the body tree (numba), for many bodies per call.

The fuser evaluates the kinematics of every tracked body several times per tick; done
through Pinocchio's Python bindings most of that time is call overhead (about 1 µs per
frame read), so the per-tick loop uses this kernel and Pinocchio stays the model's
reference (the tests hold the two equal to rounding).

Joint j of the tree has a parent joint, a fixed placement ``(R0_j, t_j)`` in its parent's
frame and a motion: a free flyer (position ``q[0:3]`` and unit quaternion ``q[3:7]`` =
(x, y, z, w)) or a rotation by ``q_j`` about a unit axis ``u_j`` of its own frame. With
the parent's world placement ``(R_p, o_p)``:

    R_j = R_p R0_j R_motion,   o_j = o_p + R_p (t_j + p_motion).

A landmark fixed at offset ``c`` in joint j's frame is at ``p = o_j + R_j c``; its point
Jacobian column for an ancestor revolute joint k is ``(R_k u_k) × (p − o_k)``, and for the
free flyer (tangent = linear and angular velocity in the pelvis frame) ``R_k e_i`` and
``(R_k e_i) × (p − o_k)``, i = x, y, z — Pinocchio's conventions.

:func:`integrate_kernel` and :func:`difference_kernel` are the configuration space's
``q ⊕ v`` and ``q₁ ⊖ q₀`` (``pinocchio.integrate`` / ``difference``): a revolute
coordinate adds, a free flyer moves on SE(3) in its own frame, ``M₁ = M₀ exp(v)`` and
``v = log(M₀⁻¹ M₁)`` (Sola, Deray & Atchuthan 2018, "A micro Lie theory for state
estimation in robotics", arXiv:1812.01537, eqs. 156-174). With θ = ‖ω‖ and
``V(ω) = I + a [ω]× + b [ω]×²``, ``exp(ν, ω) = (Exp(ω), V(ω) ν)`` and
``V(ω)⁻¹ = I − ½[ω]× + c [ω]×²``, where

    a = (1 − cos θ)/θ² = ½ (sin(θ/2) / (θ/2))²,   b = (θ − sin θ)/θ³,
    c = (1 − (θ/2) cot(θ/2)) / θ²;

a is evaluated in its half-angle form (no cancellation), b and c, which cancel for small
θ, by their Taylor series below θ = 0.5 (b) and 0.6 (c), truncated after the terms in
θ¹⁰ and θ¹² (relative error below 10⁻¹⁴ on each side of the switch, checked against
60-digit arithmetic).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["difference_kernel", "fk_kernel", "integrate_kernel", "ring_append"]

_B_SERIES = 0.5  # below these angles (rad), b and c are evaluated by their series
_C_SERIES = 0.6


@numba.njit(cache=True, inline="always")
def _sinc_half(th: float) -> float:  # pragma: no cover - compiled
    """sin(θ/2) / (θ/2)."""
    h = 0.5 * th
    return np.sin(h) / h if h > 1e-8 else 1.0 - h * h / 6.0


@numba.njit(cache=True, inline="always")
def _coef_b(th: float, t2: float) -> float:  # pragma: no cover - compiled
    """(θ − sin θ)/θ³."""
    if th >= _B_SERIES:
        return (th - np.sin(th)) / (t2 * th)
    # 1/3! − θ²/5! + θ⁴/7! − θ⁶/9! + θ⁸/11! − θ¹⁰/13!
    p = -1.0 / 6227020800.0
    for d in (39916800.0, -362880.0, 5040.0, -120.0, 6.0):
        p = p * t2 + 1.0 / d
    return p


@numba.njit(cache=True, inline="always")
def _coef_c(th: float, t2: float) -> float:  # pragma: no cover - compiled
    """(1 − (θ/2) cot(θ/2)) / θ² (the series from x cot x = Σ (−4)ⁿ B₂ₙ x²ⁿ / (2n)!)."""
    if th >= _C_SERIES:
        h = 0.5 * th
        return (1.0 - h * np.cos(h) / np.sin(h)) / t2
    p = 1.0 / 74724249600.0
    for d in (1307674368000.0 / 691.0, 47900160.0, 1209600.0, 30240.0, 720.0, 12.0):
        p = p * t2 + 1.0 / d
    return p


@numba.njit(cache=True, fastmath=False)
def fk_kernel(
    q: NDArray[np.float64],  # (B, nq)
    parents: NDArray[np.int64],  # (nj,) parent joint (joint 0 is the world)
    free: NDArray[np.bool_],  # (nj,) free-flyer joints
    axes: NDArray[np.float64],  # (nj, 3) revolute axes, local
    rot0: NDArray[np.float64],  # (nj, 3, 3) placement rotations
    placed: NDArray[np.float64],  # (B, nj + L, 3) joint translations, landmark offsets
    idx_q: NDArray[np.int64],  # (nj,)
    idx_v: NDArray[np.int64],  # (nj,)
    lm_joint: NDArray[np.int64],  # (n,) parent joint of each landmark
    lm_row: NDArray[np.int64],  # (n,) row of each landmark's offset in ``placed``
    chain_ptr: NDArray[np.int64],  # (n + 1,) CSR pointers into chain
    chain: NDArray[np.int64],  # supporting joints of each landmark
    pos: NDArray[np.float64],  # out (B, n, 3)
    jac: NDArray[np.float64],  # out (B, n, 3, nv), or shape (0, 0, 0, 0) for none
) -> None:  # pragma: no cover - compiled
    n_b = q.shape[0]
    nj = parents.shape[0]
    n = lm_joint.shape[0]
    want_jac = jac.shape[0] > 0
    R = np.empty((nj, 3, 3))
    o = np.empty((nj, 3))
    Rm = np.empty((3, 3))
    A = np.empty((3, 3))
    t = np.empty(3)
    R[0] = 0.0
    R[0, 0, 0] = R[0, 1, 1] = R[0, 2, 2] = 1.0
    o[0] = 0.0
    for b in range(n_b):
        for j in range(1, nj):
            p = parents[j]
            qi = idx_q[j]
            if free[j]:
                x, y, z, w = q[b, qi + 3], q[b, qi + 4], q[b, qi + 5], q[b, qi + 6]
                Rm[0, 0] = 1.0 - 2.0 * (y * y + z * z)
                Rm[0, 1] = 2.0 * (x * y - z * w)
                Rm[0, 2] = 2.0 * (x * z + y * w)
                Rm[1, 0] = 2.0 * (x * y + z * w)
                Rm[1, 1] = 1.0 - 2.0 * (x * x + z * z)
                Rm[1, 2] = 2.0 * (y * z - x * w)
                Rm[2, 0] = 2.0 * (x * z - y * w)
                Rm[2, 1] = 2.0 * (y * z + x * w)
                Rm[2, 2] = 1.0 - 2.0 * (x * x + y * y)
                for r in range(3):
                    t[r] = placed[b, j, r]
                    for cc in range(3):
                        t[r] += rot0[j, r, cc] * q[b, qi + cc]
            else:
                th = q[b, qi]
                c, s = np.cos(th), np.sin(th)
                ux, uy, uz = axes[j, 0], axes[j, 1], axes[j, 2]
                k = 1.0 - c
                Rm[0, 0] = c + k * ux * ux
                Rm[0, 1] = k * ux * uy - s * uz
                Rm[0, 2] = k * ux * uz + s * uy
                Rm[1, 0] = k * ux * uy + s * uz
                Rm[1, 1] = c + k * uy * uy
                Rm[1, 2] = k * uy * uz - s * ux
                Rm[2, 0] = k * ux * uz - s * uy
                Rm[2, 1] = k * uy * uz + s * ux
                Rm[2, 2] = c + k * uz * uz
                t[0], t[1], t[2] = placed[b, j, 0], placed[b, j, 1], placed[b, j, 2]
            for r in range(3):
                for cc in range(3):
                    A[r, cc] = R[p, r, 0] * rot0[j, 0, cc] + R[p, r, 1] * rot0[j, 1, cc]
                    A[r, cc] += R[p, r, 2] * rot0[j, 2, cc]
            for r in range(3):
                o[j, r] = o[p, r] + R[p, r, 0] * t[0] + R[p, r, 1] * t[1] + R[p, r, 2] * t[2]
                for cc in range(3):
                    R[j, r, cc] = A[r, 0] * Rm[0, cc] + A[r, 1] * Rm[1, cc] + A[r, 2] * Rm[2, cc]
        for i in range(n):
            j = lm_joint[i]
            c0, c1, c2 = placed[b, lm_row[i], 0], placed[b, lm_row[i], 1], placed[b, lm_row[i], 2]
            for r in range(3):
                pos[b, i, r] = o[j, r] + R[j, r, 0] * c0 + R[j, r, 1] * c1 + R[j, r, 2] * c2
            if not want_jac:
                continue
            jac[b, i, :, :] = 0.0
            for m in range(chain_ptr[i], chain_ptr[i + 1]):
                k = chain[m]
                dx = pos[b, i, 0] - o[k, 0]
                dy = pos[b, i, 1] - o[k, 1]
                dz = pos[b, i, 2] - o[k, 2]
                v = idx_v[k]
                if free[k]:
                    for e in range(3):
                        ax, ay, az = R[k, 0, e], R[k, 1, e], R[k, 2, e]
                        jac[b, i, 0, v + e] = ax
                        jac[b, i, 1, v + e] = ay
                        jac[b, i, 2, v + e] = az
                        jac[b, i, 0, v + 3 + e] = ay * dz - az * dy
                        jac[b, i, 1, v + 3 + e] = az * dx - ax * dz
                        jac[b, i, 2, v + 3 + e] = ax * dy - ay * dx
                else:
                    ax = R[k, 0, 0] * axes[k, 0] + R[k, 0, 1] * axes[k, 1] + R[k, 0, 2] * axes[k, 2]
                    ay = R[k, 1, 0] * axes[k, 0] + R[k, 1, 1] * axes[k, 1] + R[k, 1, 2] * axes[k, 2]
                    az = R[k, 2, 0] * axes[k, 0] + R[k, 2, 1] * axes[k, 1] + R[k, 2, 2] * axes[k, 2]
                    jac[b, i, 0, v] = ay * dz - az * dy
                    jac[b, i, 1, v] = az * dx - ax * dz
                    jac[b, i, 2, v] = ax * dy - ay * dx


@numba.njit(cache=True)
def ring_append(
    buf: NDArray[np.float64],  # (nb, window) one ring buffer per bone, written in place
    count: NDArray[np.int64],  # (nb,) samples each bone has had, updated in place
    lengths: NDArray[np.float64],  # (D, M) measured pair lengths of D skeletons (NaN: none)
    pairs: NDArray[np.int64],  # (nb, P) the pairs of each bone, padded
    real: NDArray[np.bool_],  # (nb, P) which entries of ``pairs`` are real
) -> None:  # pragma: no cover - compiled
    """Append, skeleton by skeleton and pair by pair, every finite length to its bone's
    ring buffer (the last ``window`` samples of each bone are kept)."""
    w = buf.shape[1]
    for d in range(lengths.shape[0]):
        for b in range(pairs.shape[0]):
            for p in range(pairs.shape[1]):
                if real[b, p]:
                    v = lengths[d, pairs[b, p]]
                    if np.isfinite(v):
                        buf[b, count[b] % w] = v
                        count[b] += 1


@numba.njit(cache=True, inline="always")
def _rotate(
    x: float, y: float, z: float, w: float, u: NDArray[np.float64], out: NDArray[np.float64]
) -> None:  # pragma: no cover - compiled
    """out = R(x, y, z, w) u, with R the rotation matrix of the quaternion as the FK
    kernel (and Eigen) form it (exact for a unit quaternion)."""
    a, b, c = u[0], u[1], u[2]
    out[0] = (1.0 - 2.0 * (y * y + z * z)) * a + 2.0 * (x * y - z * w) * b
    out[0] += 2.0 * (x * z + y * w) * c
    out[1] = 2.0 * (x * y + z * w) * a + (1.0 - 2.0 * (x * x + z * z)) * b
    out[1] += 2.0 * (y * z - x * w) * c
    out[2] = 2.0 * (x * z - y * w) * a + 2.0 * (y * z + x * w) * b
    out[2] += (1.0 - 2.0 * (x * x + y * y)) * c


@numba.njit(cache=True, inline="always")
def _skew2(
    wx: float,
    wy: float,
    wz: float,
    a: float,
    b: float,
    u: NDArray[np.float64],
    o: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """o = (I + a[ω]× + b[ω]×²) u."""
    cx = wy * u[2] - wz * u[1]  # ω × u
    cy = wz * u[0] - wx * u[2]
    cz = wx * u[1] - wy * u[0]
    o[0] = u[0] + a * cx + b * (wy * cz - wz * cy)
    o[1] = u[1] + a * cy + b * (wz * cx - wx * cz)
    o[2] = u[2] + a * cz + b * (wx * cy - wy * cx)


@numba.njit(cache=True)
def integrate_kernel(
    q: NDArray[np.float64],  # (B, nq)
    v: NDArray[np.float64],  # (B, nv) tangent steps
    free: NDArray[np.bool_],  # (nj,) free-flyer joints (joint 0, the world, is skipped)
    idx_q: NDArray[np.int64],  # (nj,)
    idx_v: NDArray[np.int64],  # (nj,)
    out: NDArray[np.float64],  # out (B, nq): q ⊕ v (may be ``q`` itself)
) -> None:  # pragma: no cover - compiled
    """``q ⊕ v`` of every body (``pinocchio.integrate``); quaternions are renormalised."""
    u = np.empty(3)
    d = np.empty(3)
    for b in range(q.shape[0]):
        for j in range(1, free.shape[0]):
            i, k = idx_q[j], idx_v[j]
            if not free[j]:
                out[b, i] = q[b, i] + v[b, k]
                continue
            wx, wy, wz = v[b, k + 3], v[b, k + 4], v[b, k + 5]
            t2 = wx * wx + wy * wy + wz * wz
            th = np.sqrt(t2)
            sh = _sinc_half(th)
            a = 0.5 * sh * sh
            c = _coef_b(th, t2)
            s = 0.5 * sh  # sin(θ/2)/θ
            u[0], u[1], u[2] = v[b, k], v[b, k + 1], v[b, k + 2]
            _skew2(wx, wy, wz, a, c, u, d)  # V(ω) ν
            x0, y0, z0, w0 = q[b, i + 3], q[b, i + 4], q[b, i + 5], q[b, i + 6]
            _rotate(x0, y0, z0, w0, d, u)  # R₀ V(ω) ν
            ex, ey, ez, ew = wx * s, wy * s, wz * s, np.cos(0.5 * th)  # Exp(ω)
            x1 = w0 * ex + ew * x0 + (y0 * ez - z0 * ey)  # q₀ ⊗ Exp(ω)
            y1 = w0 * ey + ew * y0 + (z0 * ex - x0 * ez)
            z1 = w0 * ez + ew * z0 + (x0 * ey - y0 * ex)
            w1 = w0 * ew - (x0 * ex + y0 * ey + z0 * ez)
            n = 1.0 / np.sqrt(x1 * x1 + y1 * y1 + z1 * z1 + w1 * w1)
            if ew < 0.0:  # as Pinocchio: the sign nearer q₀ (θ > π)
                n = -n
            for r in range(3):
                out[b, i + r] = q[b, i + r] + u[r]
            out[b, i + 3], out[b, i + 4], out[b, i + 5], out[b, i + 6] = (
                x1 * n, y1 * n, z1 * n, w1 * n
            )  # fmt: skip


@numba.njit(cache=True)
def difference_kernel(
    q0: NDArray[np.float64],  # (B, nq)
    q1: NDArray[np.float64],  # (B, nq)
    free: NDArray[np.bool_],  # (nj,)
    idx_q: NDArray[np.int64],  # (nj,)
    idx_v: NDArray[np.int64],  # (nj,)
    out: NDArray[np.float64],  # out (B, nv): q₁ ⊖ q₀
) -> None:  # pragma: no cover - compiled
    """``q₁ ⊖ q₀`` of every body (``pinocchio.difference``): the v with q₀ ⊕ v = q₁."""
    u = np.empty(3)
    d = np.empty(3)
    for b in range(q0.shape[0]):
        for j in range(1, free.shape[0]):
            i, k = idx_q[j], idx_v[j]
            if not free[j]:
                out[b, k] = q1[b, i] - q0[b, i]
                continue
            x0, y0, z0, w0 = q0[b, i + 3], q0[b, i + 4], q0[b, i + 5], q0[b, i + 6]
            x1, y1, z1, w1 = q1[b, i + 3], q1[b, i + 4], q1[b, i + 5], q1[b, i + 6]
            n0 = 1.0 / (x0 * x0 + y0 * y0 + z0 * z0 + w0 * w0)  # q₀⁻¹ = conj(q₀)/‖q₀‖²
            cx, cy, cz, cw = -x0 * n0, -y0 * n0, -z0 * n0, w0 * n0
            rx = cw * x1 + w1 * cx + (cy * z1 - cz * y1)  # q₀⁻¹ ⊗ q₁
            ry = cw * y1 + w1 * cy + (cz * x1 - cx * z1)
            rz = cw * z1 + w1 * cz + (cx * y1 - cy * x1)
            rw = cw * w1 - (cx * x1 + cy * y1 + cz * z1)
            if rw < 0.0:  # the shorter way round: θ ≤ π
                rx, ry, rz, rw = -rx, -ry, -rz, -rw
            sn = np.sqrt(rx * rx + ry * ry + rz * rz)
            if sn < 1e-12:
                f = 2.0 / rw
            else:
                f = 2.0 * np.arctan2(sn, rw) / sn
            wx, wy, wz = rx * f, ry * f, rz * f  # Log of the relative rotation
            t2 = wx * wx + wy * wy + wz * wz
            th = np.sqrt(t2)
            c = _coef_c(th, t2)
            for r in range(3):
                d[r] = q1[b, i + r] - q0[b, i + r]
            _rotate(-x0, -y0, -z0, w0, d, u)  # R₀ᵀ (t₁ − t₀)
            _skew2(wx, wy, wz, -0.5, c, u, d)  # V(ω)⁻¹ of it
            for r in range(3):
                out[b, k + r] = d[r]
            out[b, k + 3], out[b, k + 4], out[b, k + 5] = wx, wy, wz
