"""A pure-numpy reference of the body model's kinematics, written from the model file.

Independent of Pinocchio: segment frames are composed as
``T_seg = T_parent · Trans(H s_parent origin) · Π_k Rot(axis_k, q_k)`` and a landmark is
``T_seg · (H s_seg offset)``. The root pose is given as (t, R) directly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cometh.model.definition import ModelDefinition


def rot(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rodrigues: rotation by ``angle`` about unit ``axis``."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def quat_to_R(q_xyzw: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = np.asarray(q_xyzw, float) / np.linalg.norm(q_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass
class RefResult:
    positions: dict[str, NDArray[np.float64]]
    segment_R: dict[str, NDArray[np.float64]]
    segment_t: dict[str, NDArray[np.float64]]
    # per DOF: world axis and a point on it
    dof_axis: dict[str, NDArray[np.float64]]
    dof_point: dict[str, NDArray[np.float64]]
    dof_segment: dict[str, str]


def reference_fk(
    d: ModelDefinition,
    height: float,
    scales: Mapping[str, float],
    root_t: NDArray[np.float64],
    root_R: NDArray[np.float64],
    angles: Mapping[str, float],
) -> RefResult:
    axes = {x.name: np.asarray(x.axis, float) for x in d.dofs}
    R_of: dict[str, NDArray[np.float64]] = {}
    t_of: dict[str, NDArray[np.float64]] = {}
    dof_axis, dof_point, dof_seg = {}, {}, {}
    for s in d.segments:
        if s.parent is None:
            R, t = np.asarray(root_R, float), np.asarray(root_t, float)
        else:
            Rp, tp = R_of[s.parent], t_of[s.parent]
            t = tp + Rp @ (height * scales.get(s.parent, 1.0) * np.asarray(s.origin))
            R = Rp.copy()
            for name in s.dofs:
                dof_axis[name] = R @ axes[name]
                dof_point[name] = t
                dof_seg[name] = s.name
                R = R @ rot(axes[name], angles.get(name, 0.0))
        R_of[s.name], t_of[s.name] = R, t
    pos = {
        lm.name: t_of[lm.segment]
        + R_of[lm.segment] @ (height * scales.get(lm.segment, 1.0) * np.asarray(lm.offset))
        for lm in d.landmarks
    }
    return RefResult(pos, R_of, t_of, dof_axis, dof_point, dof_seg)


def ancestors(d: ModelDefinition, segment: str) -> set[str]:
    out = set()
    s: str | None = segment
    while s is not None:
        out.add(s)
        s = d.segment(s).parent
    return out


def reference_jacobian(
    d: ModelDefinition,
    ref: RefResult,
    root_t: NDArray[np.float64],
    root_R: NDArray[np.float64],
    names: list[str],
    dof_order: list[str],
) -> NDArray[np.float64]:
    """Geometric point Jacobians (n, 3, 49) in the tangent order ``dof_order``.

    Root translation columns: ``R e_i``; root rotation (local): ``(R e_i) x (p - t)``;
    revolute DOF k with world axis a_k through o_k: ``a_k x (p - o_k)`` if it supports p.
    """
    lm_seg = {lm.name: lm.segment for lm in d.landmarks}
    J = np.zeros((len(names), 3, len(dof_order)))
    for i, n in enumerate(names):
        p = ref.positions[n]
        anc = ancestors(d, lm_seg[n])
        for c, dof in enumerate(dof_order):
            if c < 3:
                J[i, :, c] = root_R[:, c]
            elif c < 6:
                J[i, :, c] = np.cross(root_R[:, c - 3], p - root_t)
            elif ref.dof_segment[dof] in anc:
                J[i, :, c] = np.cross(ref.dof_axis[dof], p - ref.dof_point[dof])
    return J
