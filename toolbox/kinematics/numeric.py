"""Numeric kinematics of points rigidly attached to links, through Pinocchio.

All positions are in the world frame of the model, m. A point is given either in the
coordinates of a frame (``p_local``) or in world coordinates at the current configuration
(``p_world``); its position Jacobian is that of the frame shifted to the point:

    J_p = J_v - [p - o]_x J_w,

with ``J_v``, ``J_w`` the linear and angular rows of the frame Jacobian expressed in
``LOCAL_WORLD_ALIGNED`` (origin ``o`` of the frame, axes of the world).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..errors import DimensionError


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v]_x`` with ``[v]_x w = v x w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def frame_placements(
    model: pin.Model, data: pin.Data, q: np.ndarray, frame_ids: Sequence[int]
) -> list[pin.SE3]:
    """World placements of frames at the full configuration ``q`` (``model.nq``)."""
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    out = []
    for fid in frame_ids:
        pin.updateFramePlacement(model, data, int(fid))
        out.append(data.oMf[int(fid)].copy())
    return out


def point_positions(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    frame_ids: Sequence[int],
    points_local: np.ndarray,
) -> np.ndarray:
    """World positions (k, 3), m, of points given in frame coordinates (k, 3), m.

    Point ``i`` is rigidly attached to frame ``frame_ids[i]``.
    """
    points_local = np.atleast_2d(np.asarray(points_local, dtype=float))
    if points_local.shape != (len(frame_ids), 3):
        raise DimensionError(
            f"points_local must have shape ({len(frame_ids)}, 3), got {points_local.shape}"
        )
    placements = frame_placements(model, data, q, frame_ids)
    return np.array([M.act(p) for M, p in zip(placements, points_local, strict=True)])


def point_jacobian(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    frame_id: int,
    p_world: np.ndarray,
    columns: np.ndarray | None = None,
) -> np.ndarray:
    """Position Jacobian (3, k) of a point rigidly attached to a frame.

    Parameters
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The kinematic model and a data buffer of it.
    q : numpy.ndarray
        Full configuration, ``model.nq``.
    frame_id : int
        Frame the point moves with.
    p_world : numpy.ndarray
        The point's world position at ``q``, m, (3,).
    columns : numpy.ndarray of int, optional
        Tangent columns to keep (the actuated joints' ``idx_v``); default all ``model.nv``.

    Returns
    -------
    numpy.ndarray
        ``d p / d q_dot`` restricted to ``columns``, m/rad (m/m for prismatic joints).
    """
    p_world = np.asarray(p_world, dtype=float).reshape(3)
    pin.computeJointJacobians(model, data, np.asarray(q, dtype=float))
    pin.updateFramePlacement(model, data, int(frame_id))
    # reshape: for a model with one degree of freedom Pinocchio returns a flat (6,) array
    J = np.reshape(pin.getFrameJacobian(model, data, int(frame_id), pin.LOCAL_WORLD_ALIGNED),
                   (6, model.nv))
    r = p_world - data.oMf[int(frame_id)].translation
    Jp = J[:3] - skew(r) @ J[3:]
    return Jp if columns is None else Jp[:, np.asarray(columns, dtype=int)]


def point_jacobian_local(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    frame_id: int,
    p_local: np.ndarray,
    columns: np.ndarray | None = None,
) -> np.ndarray:
    """Like :func:`point_jacobian`, with the point in frame coordinates (3,), m."""
    (p_world,) = point_positions(model, data, q, [frame_id], np.reshape(p_local, (1, 3)))
    return point_jacobian(model, data, q, frame_id, p_world, columns)
