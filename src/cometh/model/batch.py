"""Forward kinematics of many bodies at once, for the fuser's per-tick loop.

Each body keeps its own Pinocchio model (its own scaling), so the joint placements are
computed one body at a time by Pinocchio; everything after that — collecting landmark
positions and turning the joints' world-frame motion axes into point Jacobians — is done
once for the whole batch. For landmark i at world position p_i and tangent coordinate j
with world-frame spatial axis ``[v_j; ω_j]`` (Pinocchio's ``data.J`` after
``computeJointJacobians``), the point Jacobian column is

    ∂p_i/∂dq_j = v_j − [p_i]× ω_j     if j supports landmark i, else 0,

the same as :meth:`BodyModel.fk`, which it matches to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cometh.errors import ModelError
from cometh.model.body import _SKEW_AT, _SKEW_FROM, _SKEW_SIGN, BodyModel, LandmarkSet
from cometh.model.kernels import difference_kernel, fk_kernel, integrate_kernel

__all__ = [
    "KinematicsBatch",
    "difference_batch",
    "fk_batch",
    "fk_batch_pinocchio",
    "integrate_batch",
]


@dataclass(frozen=True)
class KinematicsBatch:
    """Forward kinematics of B bodies.

    Attributes:
        positions_m: (B, n, 3) world positions of the n landmarks.
        jacobians: (B, n, 3, nv) point Jacobians, or ``None`` when not requested.
    """

    positions_m: NDArray[np.float64]
    jacobians: NDArray[np.float64] | None = None


def fk_batch(
    models: Sequence[BodyModel],
    qs: NDArray[np.floating],
    landmarks: LandmarkSet,
    *,
    jacobians: bool = False,
    placements_m: NDArray[np.float64] | None = None,
) -> KinematicsBatch:
    """Landmark positions (and point Jacobians) of B bodies, by the compiled kernel
    (:func:`cometh.model.kernels.fk_kernel`; equal to :func:`fk_batch_pinocchio`).

    Args:
        models: B body models sharing one definition (``landmarks`` from any of them).
        qs: (B, nq) configurations.
        landmarks: the n landmarks to evaluate.
        placements_m: the models' :attr:`BodyModel.placements_m` stacked (B, ., 3), when
            the caller has them (saves gathering them again).
    """
    q = np.ascontiguousarray(qs, dtype=float)
    n_b = len(models)
    n = len(landmarks.frames)
    if n_b == 0:
        return KinematicsBatch(np.zeros((0, n, 3)), np.zeros((0, n, 3, 0)) if jacobians else None)
    body = models[0]
    if q.shape != (n_b, body.nq) or not np.isfinite(q).all():
        raise ModelError(f"qs must be finite of shape ({n_b}, {body.nq}), got {q.shape}")
    tree = body.tree
    placed = np.stack([m.placements_m for m in models]) if placements_m is None else placements_m
    pos = np.empty((n_b, n, 3))
    jac = np.empty((n_b, n, 3, body.nv)) if jacobians else np.empty((0, 0, 0, 0))
    fk_kernel(
        q, tree.parents, tree.free, tree.axes, tree.rot0, placed, tree.idx_q, tree.idx_v,
        np.asarray(landmarks.parent_joints, dtype=np.int64),
        (body.model.njoints + landmarks.index).astype(np.int64), landmarks.chain_ptr,
        landmarks.chain, pos, jac,
    )  # fmt: skip
    return KinematicsBatch(pos, jac if jacobians else None)


def fk_batch_pinocchio(
    models: Sequence[BodyModel],
    qs: NDArray[np.floating],
    landmarks: LandmarkSet,
    *,
    jacobians: bool = False,
) -> KinematicsBatch:
    """:func:`fk_batch` through Pinocchio (``computeJointJacobians``, frame placements),
    one body at a time: the reference of the compiled kernel."""
    q = np.ascontiguousarray(qs, dtype=float)
    n_b = len(models)
    n = len(landmarks.frames)
    if n_b == 0:
        return KinematicsBatch(np.zeros((0, n, 3)), np.zeros((0, n, 3, 0)) if jacobians else None)
    nq, nv = models[0].nq, models[0].nv
    if q.shape != (n_b, nq) or not np.isfinite(q).all():
        raise ModelError(f"qs must be finite of shape ({n_b}, {nq}), got {q.shape}")
    pos = np.empty((n_b, n, 3))
    axes = np.empty((n_b, 6, nv)) if jacobians else None
    place = pin.updateFramePlacement  # one frame at a time: cheaper than all of them
    frames = landmarks.frames
    for b, body in enumerate(models):
        m, data = body.model, body.data
        if axes is not None:
            pin.computeJointJacobians(m, data, q[b])
            axes[b] = data.J
        else:
            pin.forwardKinematics(m, data, q[b])
        pos[b] = [place(m, data, f).translation for f in frames]
    if axes is None:
        return KinematicsBatch(pos)
    skew = np.zeros((n_b, n, 9))
    skew[:, :, _SKEW_AT] = pos[:, :, _SKEW_FROM] * _SKEW_SIGN  # [p]x, row-major
    J = axes[:, None, :3] - (skew.reshape(n_b, 3 * n, 3) @ axes[:, 3:]).reshape(n_b, n, 3, nv)
    J *= landmarks.support[None, :, None, :]
    return KinematicsBatch(pos, J)


def integrate_batch(
    models: Sequence[BodyModel], qs: NDArray[np.floating], dqs: NDArray[np.floating]
) -> NDArray[np.float64]:
    """``q_b ⊕ dq_b`` for every body (``pinocchio.integrate``, compiled:
    :func:`cometh.model.kernels.integrate_kernel`): (B, nq) from (B, nq) and (B, nv)."""
    q = np.ascontiguousarray(qs, dtype=float)
    out = np.empty_like(q)
    if models:
        tree = models[0].tree
        integrate_kernel(q, np.ascontiguousarray(dqs, dtype=float), tree.free, tree.idx_q,
                         tree.idx_v, out)  # fmt: skip
    return out


def difference_batch(
    models: Sequence[BodyModel], q0: NDArray[np.floating], q1: NDArray[np.floating]
) -> NDArray[np.float64]:
    """``q1_b ⊖ q0_b`` for every body (``pinocchio.difference``, compiled:
    :func:`cometh.model.kernels.difference_kernel`): (B, nv) from two (B, nq)."""
    nv = models[0].nv if models else 0
    out = np.empty((len(models), nv))
    if models:
        tree = models[0].tree
        difference_kernel(np.ascontiguousarray(q0, dtype=float),
                          np.ascontiguousarray(q1, dtype=float), tree.free, tree.idx_q,
                          tree.idx_v, out)  # fmt: skip
    return out
