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

from robots.robot import KinematicSnapshot
from toolbox.geometry import CapsuleDistance, fast_pairwise_capsule_distance, reach_bound

from .config import ControllerConfig

PAD_H = 1e3  # right-hand side of an empty row (never active; presolve drops it)


#: capsules (P0, P1, radii), end-point Jacobians (J0, J1) and end effector at one q
RobotGeometry = KinematicSnapshot


def robot_geometry(robot, q: np.ndarray) -> RobotGeometry:
    """Capsules, Jacobians and end effector of ``robot`` at ``q`` (one generated-code call)."""
    return robot.snapshot(q)


@dataclass(frozen=True)
class SafetyRows:
    """E (max_pairs, n), H (max_pairs,), the pairs used and all pair distances."""

    E: np.ndarray
    H: np.ndarray
    pairs: np.ndarray          # (k, 2) robot capsule, human capsule
    distances: CapsuleDistance  # all pairs, fields (nr, nh)
    jacobians: np.ndarray      # (nr, nh, 3, n) of the closest robot axis points, m/rad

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
    dist = fast_pairwise_capsule_distance(geo.P0, geo.P1, geo.radii, S0, S1, SR)
    d = dist.distance
    n = geo.J0.shape[2]
    order = np.argsort(d, axis=None)
    order = order[d.reshape(-1)[order] < cfg.pair_cutoff][: cfg.max_pairs]
    pairs = np.column_stack(np.unravel_index(order, d.shape)) if order.size else \
        np.zeros((0, 2), int)
    E = np.zeros((cfg.max_pairs, n))
    H = np.full(cfg.max_pairs, PAD_H)
    Jp = point_jacobians(geo, dist)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        E[: len(pairs)] = np.einsum("pk,pkn->pn", dist.normal[i, j], Jp[i, j])
        H[: len(pairs)] = d[i, j] - cfg.d_min
    return SafetyRows(E, H, pairs, dist, Jp)


def reach_growth(V0: np.ndarray, V1: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                 times: np.ndarray) -> np.ndarray:
    """How far each human capsule can grow within each look-ahead time, (len(times), nh), m.

    The radius growth of :func:`toolbox.geometry.swept_capsules` about the current axis,
    for horizons ``times`` (s).
    """
    s0, s1 = np.linalg.norm(V0, axis=-1), np.linalg.norm(V1, axis=-1)
    out = []
    for T in np.asarray(times, float):
        g0, _ = reach_bound(s0, T, v_max, a_max)
        g1, _ = reach_bound(s1, T, v_max, a_max)
        out.append(np.maximum(g0, g1))
    return np.array(out)


def stagewise_bounds(rows: SafetyRows, growth_full: np.ndarray,
                     growth_stage: np.ndarray) -> np.ndarray:
    """Per-stage right-hand sides (N, max_pairs): the clearance to the volume the human
    can reach by each stage's time instead of by the end of the horizon.

    ``growth_full`` (nh,) is the growth of the swept capsules the rows were computed
    against (same axes), ``growth_stage`` (N, nh) the growth by each stage's time.
    """
    H = np.repeat(rows.H[None, :], growth_stage.shape[0], axis=0)
    for r, (_, j) in enumerate(rows.pairs):
        H[:, r] += growth_full[j] - growth_stage[:, j]
    return H
