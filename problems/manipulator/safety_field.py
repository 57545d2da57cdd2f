"""Kinetostatic safety field (Polverini, Zanchettin and Rocco 2014) and the dodge q_ev (eq. 4).

    q_ev = q_k + J_N^+ (x_trg - x_k) + (I - J_N^+ J_N) q_CSF,   q_CSF = sum_h J_h' CSF_h

Reading (method.md): CSF_h on control point h (the point of each robot capsule closest to
each human capsule) points away from the human, grows as 1/distance and vanishes at
``csf_range``; a kinetic factor (gamma + cos theta) / (gamma + 1), theta the angle between
the point's velocity and the direction to the human, makes it stronger when the point
moves towards the human.  The task step is clipped to ``task_step`` so that q_ev is a
nearby dodge, the joint change to ``dodge_step``, and q_ev stays inside the limits.

With ``csf_null_space`` the field acts only in the null space of the end-effector task, as
eq. 4 is written.  For the paper's 4 actuated joints and a 3-D position task that null
space has one dimension, which leaves almost no room to dodge; by default (reading, see
docs/reproduction.md) the field acts in the whole joint space and the task step still
pulls towards the target.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.linalg import _umath_linalg

from toolbox.geometry import row_norms

from .config import ControllerConfig
from .safety import RobotGeometry, SafetyRows

#: NumPy's thin-SVD kernel (NumPy >= 2; None before, where :func:`pinv` is NumPy's own)
_SVD_THIN = getattr(_umath_linalg, "svd_s", None)


def pinv(a: np.ndarray, rcond: float) -> np.ndarray:
    """``np.linalg.pinv(a, rcond=rcond)`` of a float64 matrix, the same floating-point
    operations (the same LAPACK kernel, cut-off and products) without that function's
    wrappers, which cost as much as its arithmetic on a 3 x 7 Jacobian.  A matrix whose
    entries or singular values do not sum to a finite number (a NaN, an infinity, an SVD
    that did not converge), or any other array, goes to ``np.linalg.pinv``: its answer or its
    ``LinAlgError``."""
    a = np.asarray(a)
    if (_SVD_THIN is None or a.ndim != 2 or a.size == 0 or a.dtype != np.float64
            or not math.isfinite(np.add.reduce(a, axis=None))):
        return np.linalg.pinv(a, rcond=rcond)
    u, s, vt = _SVD_THIN(a, signature="d->ddd")
    if not math.isfinite(np.add.reduce(s)):
        return np.linalg.pinv(a, rcond=rcond)
    large = s > rcond * np.maximum.reduce(s)
    s = np.divide(1.0, s, where=large, out=s)
    s[~large] = 0.0
    return np.matmul(vt.T, np.multiply(s[:, None], u.T))


def safety_field_torque(geo: RobotGeometry, rows: SafetyRows, qd: np.ndarray,
                        cfg: ControllerConfig) -> np.ndarray:
    """q_CSF = sum_h J_h' CSF_h, in joint space (n,)."""
    dist = rows.distances
    d = np.maximum(dist.distance, 0.01)
    magnitude = np.maximum(1.0 / d - 1.0 / cfg.csf_range, 0.0)
    if not (magnitude > 0).any():
        return np.zeros(geo.J0.shape[2])
    Jp = rows.jacobians                                  # (nr, nh, 3, n)
    v = Jp @ qd                                          # (nr, nh, 3)
    speed = row_norms(v)
    cos = np.where(speed > 1e-9, np.einsum("ijk,ijk->ij", v, dist.normal) /
                   np.maximum(speed, 1e-9), 0.0)
    kinetic = (cfg.csf_gamma + cos) / (cfg.csf_gamma + 1.0)
    force = -(magnitude * kinetic)[..., None] * dist.normal   # away from the human
    return np.einsum("ijkn,ijk->n", Jp, force)


def dodge_configuration(q: np.ndarray, qd: np.ndarray, x: np.ndarray, x_target: np.ndarray,
                        J_ee: np.ndarray, geo: RobotGeometry, rows: SafetyRows,
                        q_lower: np.ndarray, q_upper: np.ndarray,
                        cfg: ControllerConfig) -> np.ndarray:
    """q_ev of eq. 4 (rad)."""
    step = np.asarray(x_target, float) - np.asarray(x, float)
    norm = math.sqrt(step.dot(step))                     # np.linalg.norm's operations
    if norm > cfg.task_step:
        step *= cfg.task_step / norm
    Jp = pinv(J_ee, 1e-4)
    q_csf = cfg.csf_gain * safety_field_torque(geo, rows, qd, cfg)
    if cfg.csf_null_space:
        q_csf = q_csf - Jp @ (J_ee @ q_csf)
    dq = Jp @ step + q_csf
    big = np.abs(dq).max()
    if big > cfg.dodge_step:
        dq *= cfg.dodge_step / big
    margin = 1e-3
    return np.minimum(np.maximum(q + dq, q_lower + margin), q_upper - margin)   # np.clip
