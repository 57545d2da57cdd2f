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
        return float(self.distances.distance.min())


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
    pairs = np.empty((order.size, 2), np.intp)                # (row, column) of each pair
    pairs[:, 0], pairs[:, 1] = np.divmod(order, d.shape[1])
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


@dataclass(frozen=True)
class BrakingRows:
    """Parameters of the braking terminal row (:func:`braking_terminal_rows`).

    K : (max_pairs, n), m s/rad; vh : (max_pairs,), m/s; H : (max_pairs,), m.
    """

    K: np.ndarray
    vh: np.ndarray
    H: np.ndarray


def braking_terminal_rows(rows: SafetyRows, H_N: np.ndarray, rho: np.ndarray,
                          v_bar: np.ndarray, a_brake: np.ndarray,
                          v_human: np.ndarray) -> BrakingRows:
    """The braking terminal row's parameters for the safety pairs of ``rows``.

    Row r of pair (robot capsule c, body part j) reads
    ``E_r (q_N - q_k) + K_r w + vh_r tau <= H_N,r`` (docs/safety.md, "The guarantee inside
    the MPC"), with ``K_r = rho_c * v_bar / (2 a_brake)`` (m s/rad: the capsule's
    displacement per unit |qd| while braking) and ``vh_r = V_j`` (m/s: the part's speed
    cap).  The stop is the continuous one (each joint at constant ``a_brake`` until rest);
    the sampled braking law of the shield stops within one more interval (its path
    exceeds ``qd^2 / (2 a)`` by at most ``a Ts^2 / 8``, its stop time ``|qd| / a`` by at
    most ``Ts``), which the row leaves to the shield: a constant for it would apply at
    rest too and make the row infeasible whenever the person is near a stopped arm.

    Parameters
    ----------
    rows : SafetyRows
        The frozen rows of this step (their pairs).
    H_N : numpy.ndarray
        Right-hand sides of the safety rows at stage N (against the occupancy at t_N),
        (max_pairs,), m.
    rho : numpy.ndarray
        Lever-arm bounds of every robot capsule and joint, (nc, n), m
        (:func:`problems.manipulator.shield.lipschitz_radii`).
    v_bar : numpy.ndarray
        The MPC's joint speed bound (|qd| <= v_bar at every stage), (n,), rad/s.
    a_brake : numpy.ndarray
        Braking deceleration of each joint, (n,), rad/s^2.
    v_human : numpy.ndarray
        Speed cap of each body part, (nh,), m/s.
    """
    m, n = rows.E.shape
    K, vh, H = np.zeros((m, n)), np.zeros(m), np.full(m, PAD_H)
    if len(rows.pairs):
        c, j = rows.pairs[:, 0], rows.pairs[:, 1]
        k = len(rows.pairs)
        K[:k] = rho[c] * (np.asarray(v_bar, float) / (2.0 * np.asarray(a_brake, float)))
        vh[:k] = v_human[j]
        H[:k] = H_N[:k]
    return BrakingRows(K, vh, H)


@dataclass(frozen=True)
class BrakingFirstRows:
    """Per-stage parameters of the first-step braking row (:func:`braking_first_rows`).

    on : (N, 1); E : (N, max_pairs, n), m/rad; G : (N, max_pairs, n), m s/rad;
    vh : (N, max_pairs), m/s; H : (N, max_pairs), m.  Stage 0 carries the row, the later
    stages are empty.
    """

    on: np.ndarray
    E: np.ndarray
    G: np.ndarray
    vh: np.ndarray
    H: np.ndarray

    def parameters(self) -> dict:
        """The MIQP parameters (names of the system's parameters)."""
        return {"on_brake1": self.on, "E_brake1": self.E, "G_brake1": self.G,
                "vh_brake1": self.vh, "H_brake1": self.H}


def square_chord(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slope and offset of the chord of ``x^2`` over ``[lo, hi]`` (elementwise):
    ``x^2 <= alpha x + beta`` there, with equality at both ends (the tangent where
    ``lo == hi``).  ``x^2`` is convex, so no linear bound is tighter over the interval."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lo + hi, -lo * hi


def braking_first_rows(rows: SafetyRows, rho: np.ndarray, qd_lo: np.ndarray,
                       qd_hi: np.ndarray, a_brake: np.ndarray, v_human: np.ndarray,
                       N: int) -> BrakingFirstRows:
    """The first-step braking row's parameters for the safety pairs of ``rows``.

    Row r of pair (robot capsule c, body part j), at stage 0 (docs/safety.md, "The
    first-step braking row")::

        E_r (q_1 - q_k) + sum_i rho_c,i L_i + V_j tau <= H_r,      a_i tau >= |qd_1,i|

    with ``L_i`` a linear bound of joint i's braking path ``qd_1,i^2 / (2 a_i)`` over the
    speeds ``[qd_lo_i, qd_hi_i]`` it can have after the first step: the chord
    ``(alpha_i qd_1,i + beta_i) / (2 a_i)`` of :func:`square_chord` where the interval
    lies on one side of zero (so ``G_r = rho_c alpha / (2 a)``, and the constant moves to
    the right-hand side), and ``m_i |qd_1,i| / (2 a_i) <= m_i tau / 2`` with
    ``m_i = max |qd|`` over the interval where it straddles zero (added to ``vh_r``):
    exact at rest, where the chord is not.

    Parameters
    ----------
    rows : SafetyRows
        Rows against the occupancy one sample interval ahead (the volume each body part
        can reach by ``t_k + Ts``): E, H (clearance less ``d_min``) and the pairs.
    rho : numpy.ndarray
        Lever-arm bounds of every robot capsule and joint, (nc, n), m.
    qd_lo, qd_hi : numpy.ndarray
        The joint speeds the first step can reach, (n,), rad/s.
    a_brake : numpy.ndarray
        Braking deceleration of each joint, (n,), rad/s^2.
    v_human : numpy.ndarray
        Speed cap of each body part, (nh,), m/s.
    N : int
        Horizon (stages of the per-stage arrays).
    """
    m, n = rows.E.shape
    on, E = np.zeros((N, 1)), np.zeros((N, m, n))
    G, vh, H = np.zeros((N, m, n)), np.zeros((N, m)), np.full((N, m), PAD_H)
    on[0], E[0] = 1.0, rows.E
    if len(rows.pairs):
        c, j = rows.pairs[:, 0], rows.pairs[:, 1]
        k = len(rows.pairs)
        lo, hi = np.asarray(qd_lo, float), np.asarray(qd_hi, float)
        alpha, beta = square_chord(lo, hi)
        # a joint whose speeds straddle zero: its path qd^2 / (2a) <= m |qd| / (2a) <=
        # m tau / 2 (m = max |qd| there), exact at rest, where the chord is not
        cross = (lo < 0.0) & (hi > 0.0)
        alpha, beta = np.where(cross, 0.0, alpha), np.where(cross, 0.0, beta)
        reach = np.where(cross, np.maximum(-lo, hi), 0.0)
        lever = rho[c] / (2.0 * np.asarray(a_brake, float))          # (k, n)
        G[0, :k] = lever * alpha
        vh[0, :k] = v_human[j] + 0.5 * rho[c] @ reach
        H[0, :k] = rows.H[:k] - lever @ beta
    return BrakingFirstRows(on, E, G, vh, H)
