"""The joint tree of a body model as flat arrays, for the compiled kinematics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cometh.errors import ModelError

__all__ = ["KinematicTree"]


@dataclass(frozen=True)
class KinematicTree:
    """The fixed structure of a body model's joint tree, as arrays for the kernel.

    Attributes:
        parents: (nj,) parent joint (0 is the world); free: (nj,) free-flyer joints;
        axes: (nj, 3) unit rotation axes in the joint frames; rot0: (nj, 3, 3)
        placement rotations; idx_q, idx_v: (nj,) first configuration and tangent index.
    """

    parents: NDArray[np.int64]
    free: NDArray[np.bool_]
    axes: NDArray[np.float64]
    rot0: NDArray[np.float64]
    idx_q: NDArray[np.int64]
    idx_v: NDArray[np.int64]

    @classmethod
    def of(cls, m: pin.Model) -> KinematicTree:
        """The tree of a Pinocchio model of revolute joints and free flyers."""
        nj = int(m.njoints)
        data = m.createData()
        q = pin.neutral(m)
        pin.computeJointJacobians(m, data, q)
        axes = np.zeros((nj, 3))
        free = np.zeros(nj, dtype=bool)
        for j in range(1, nj):
            if m.nvs[j] == 6:
                free[j] = True
            elif m.nvs[j] == 1:  # the world axis of the joint, back in its own frame
                axes[j] = data.oMi[j].rotation.T @ np.asarray(data.J)[3:, m.idx_vs[j]]
            else:
                raise ModelError(f"joint {m.names[j]!r} is neither revolute nor a free flyer")
        return cls(
            np.array([m.parents[j] for j in range(nj)], dtype=np.int64),
            free,
            axes,
            np.array([m.jointPlacements[j].rotation for j in range(nj)]),
            np.array([m.idx_qs[j] for j in range(nj)], dtype=np.int64),
            np.array([m.idx_vs[j] for j in range(nj)], dtype=np.int64),
        )
