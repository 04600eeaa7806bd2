"""Where no camera sees a person: the uncovered spots of the room's walkable floor.

A person standing at a floor spot ``(x, y)`` is approximated by a column of points: the
spot and a ring of radius ``body_radius_m`` around it (arms reaching, the trunk bending)
at heights 0.05-2.0 m. A camera *could see* a point in front of it (``z > 0.05`` m along
its optical axis) that projects into its image and into its depth field of view (a
keypoint outside either is never detected, docs/simulator.md); depth limits are ignored,
which makes the test conservative: a spot none of whose points any camera could see is
unseen (no keypoint of a person there is ever detected). :func:`uncovered_spots` lists
such spots on a grid over the walkable area (``walk_margin_m`` inside the walls).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cometh.sim.config import SimConfig
from cometh.sim.rig import place_cameras

__all__ = ["uncovered_spots"]

FloatArray = NDArray[np.float64]
_HEIGHTS_M = (0.05, 0.5, 1.0, 1.5, 2.0)


def uncovered_spots(
    config: SimConfig, seed: int, step_m: float = 0.1, body_radius_m: float = 0.6
) -> FloatArray:
    """Floor spots (n, 2) of the walkable area that no camera of the scene's rig sees.

    Args:
        config: the scene configuration (room and rig).
        seed: the scene seed (the rig is :func:`cometh.sim.rig.place_cameras`'s).
        step_m: grid spacing (m).
        body_radius_m: radius of the ring of body points around a spot (m).

    Returns:
        The uncovered grid spots (possibly none), row-major over the grid.
    """
    r = config.room
    lim = np.array([r.width_m / 2, r.depth_m / 2]) - r.walk_margin_m
    xs = np.arange(-lim[0], lim[0] + 1e-9, step_m)
    ys = np.arange(-lim[1], lim[1] + 1e-9, step_m)
    spots = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    ang = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    ring = np.concatenate([[[0.0, 0.0]], body_radius_m * np.stack([np.cos(ang), np.sin(ang)], 1)])
    shape = (len(spots), len(_HEIGHTS_M), len(ring))
    xy = np.broadcast_to(spots[:, None, None, :] + ring[None, None, :, :], (*shape, 2))
    h = np.broadcast_to(np.array(_HEIGHTS_M)[None, :, None, None], (*shape, 1))
    pts = np.concatenate([xy, h], axis=-1)  # (S, H, R, 3)
    seen = np.zeros(len(spots), dtype=bool)
    for cam in place_cameras(config, seed):
        proj = cam.project(pts)
        vis = (proj.depth > 0.05) & cam.in_image(proj.uv) & cam.in_depth_fov(proj.uv)
        seen |= vis.reshape(len(spots), -1).any(axis=1)
    return np.asarray(spots[~seen], dtype=np.float64)
