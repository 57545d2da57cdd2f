"""Safety rows (eq. 2, 3) from robot capsules and the human's swept volumes.

For each pair (robot control capsule i, human swept capsule j) with clearance d_ij, the
point p_i of capsule i's axis closest to the human, its position Jacobian J_i (actuated
columns) and the unit normal n_ij from robot to human: a displacement dq of the joints
moves p_i towards the human by n_ij' J_i dq (first order).  One row per pair:

    n_ij' J_i (q_{k+h} - q_k) <= d_ij - d_min,   h = 1..N,

frozen at q_k over the horizon (the paper's assumption).  Only the ``max_pairs`` closest
pairs within ``pair_cutoff`` get rows; the rest are padded with empty rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolbox.geometry import CapsuleDistance, pairwise_capsule_distance

from .config import ControllerConfig

PAD_H = 1e3  # right-hand side of an empty row (never active; presolve drops it)


@dataclass(frozen=True)
class RobotGeometry:
    """Robot capsules and their end-point Jacobians at one configuration.

    P0, P1 (nc, 3) m, radii (nc,) m, J0, J1 (nc, 3, n) m/rad.
    """

    P0: np.ndarray
    P1: np.ndarray
    radii: np.ndarray
    J0: np.ndarray
    J1: np.ndarray


def robot_geometry(robot, q: np.ndarray) -> RobotGeometry:
    """Capsules and Jacobians of ``robot`` at ``q`` (one kinematics pass per capsule end)."""
    P0, P1, r = robot.capsule_endpoints(q)
    J0, J1 = robot.capsule_jacobians(q)
    return RobotGeometry(P0, P1, r, J0, J1)


@dataclass(frozen=True)
class SafetyRows:
    """E (max_pairs, n), H (max_pairs,), the pairs used and all pair distances."""

    E: np.ndarray
    H: np.ndarray
    pairs: np.ndarray          # (k, 2) robot capsule, human capsule
    distances: CapsuleDistance  # all pairs, fields (nr, nh)

    @property
    def min_distance(self) -> float:
        """Smallest robot to swept-volume distance, m."""
        return float(np.min(self.distances.distance))


def point_jacobians(geo: RobotGeometry, dist: CapsuleDistance) -> np.ndarray:
    """Jacobians of the closest axis points, (nr, nh, 3, n): J = (1 - s) J0 + s J1."""
    s = dist.s[..., None, None]
    return (1.0 - s) * geo.J0[:, None] + s * geo.J1[:, None]


def safety_rows(geo: RobotGeometry, S0: np.ndarray, S1: np.ndarray, SR: np.ndarray,
                cfg: ControllerConfig) -> SafetyRows:
    """Rows E, H of the safety constraint against obstacle capsules (S0, S1, SR)."""
    dist = pairwise_capsule_distance(geo.P0, geo.P1, geo.radii, S0, S1, SR)
    d = dist.distance
    n = geo.J0.shape[2]
    order = np.argsort(d, axis=None)
    order = order[d.reshape(-1)[order] < cfg.pair_cutoff][: cfg.max_pairs]
    pairs = np.column_stack(np.unravel_index(order, d.shape)) if order.size else \
        np.zeros((0, 2), int)
    E = np.zeros((cfg.max_pairs, n))
    H = np.full(cfg.max_pairs, PAD_H)
    Jp = point_jacobians(geo, dist)
    for r, (i, j) in enumerate(pairs):
        E[r] = dist.normal[i, j] @ Jp[i, j]
        H[r] = d[i, j] - cfg.d_min
    return SafetyRows(E, H, pairs, dist)
