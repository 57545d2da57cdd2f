"""The independent safety audit of a closed-loop run (ISO/TS 15066).

It uses the true human capsules (never the swept volumes a controller saw) against the
robot's control capsules, at :data:`SUBSTEPS` + 1 instants of every sample interval, and
reports for each step the smallest distance, the protective separation distance S_p at
the robot's speed, and, for a step with a contact (distance <= 0 at some instant), what
ISO/TS 15066 distinguishes:

* whether the robot was **moving** (its fastest capsule point above
  :data:`REST_SPEED_MPS`) or **at rest**: speed and separation monitoring allows a
  contact only with a robot at rest (a person walking into a stopped arm);
* the **robot speed** at the contact (its fastest point, and its point in contact);
* the **energy transferred** by the robot, ``E = 1/2 mu v^2`` (ISO/TS 15066 Annex A,
  transient contact), with ``v`` the speed of the robot's contact point towards the
  person along the contact normal (the person's own motion is not energy the robot
  delivers: a hand that hits a stopped arm gets E = 0) and ``mu = (1/m_H + 1/m_R)^-1`` the
  reduced mass of the body region ``m_H`` (:data:`BODY_REGION_MASS_KG`, the annex's
  Table A.3) and of the robot, ``m_R = M/2 + m_L`` (M: the mass of the moving links, m_L:
  the payload);
* the **approach speed**: how fast the robot's contact point and the person's close in
  along the normal (both motions), for reference.

Of several contact instants within one step the largest speeds and energy are kept.
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from robots.robot import snapshot_points
from toolbox.buffers import bind_buffers
from toolbox.geometry import axis_distances_sx, fast_pairwise_capsule_distance, row_norms
from toolbox.reductions.compiled import compiled_or_interpreted

__all__ = ["SUBSTEPS", "REST_SPEED_MPS", "BODY_REGION_MASS_KG", "DEFAULT_MOVING_MASS_KG",
           "Contact", "distance_at", "true_distance", "true_distance_reference", "robot_speed",
           "contact", "robot_effective_mass", "body_region_mass"]

SUBSTEPS = 5  # true distances are checked at this many instants per sample interval, + 1

#: a robot whose fastest capsule point is slower than this (m/s) counts as at rest
REST_SPEED_MPS = 0.01

#: effective masses of the body regions, kg (ISO/TS 15066 Table A.3), by the human
#: model's capsule names (their side suffix removed)
BODY_REGION_MASS_KG = {"head": 4.4, "torso": 40.0, "pelvis": 40.0, "upper_arm": 3.0,
                       "forearm": 2.0, "hand": 0.6}

#: moving mass M (kg) assumed for a robot whose file gives no link masses (YuMi's URDF
#: omits them): a round figure for one arm of a dual-arm robot of about 40 kg, an
#: assumption that scales every energy of such a robot, not a measured mass
DEFAULT_MOVING_MASS_KG = 10.0


@dataclass(frozen=True)
class Contact:
    """What the audit records of one step with a contact.

    robot_speed : fastest capsule point of the robot, m/s; moving : ``robot_speed >
    REST_SPEED_MPS``; contact_speed : speed of the robot's point in contact, m/s;
    approach_speed : speed at which it and the person's point close in along the contact
    normal, m/s (>= 0); energy : energy transferred by the robot, J (from the robot's
    speed along the normal); body_region : the person's capsule in contact.
    """

    robot_speed: float
    moving: bool
    contact_speed: float
    approach_speed: float
    energy: float
    body_region: str


def _state_at(q0, qd0, u, tau: float) -> tuple[np.ndarray, np.ndarray]:
    return q0 + tau * qd0 + 0.5 * tau ** 2 * u, qd0 + tau * u


def _distances(robot, q, h):
    g = robot.snapshot(q)
    return g, fast_pairwise_capsule_distance(g.P0, g.P1, g.radii, h.P0, h.P1, h.radii)


def distance_at(robot, q, human) -> float:
    """Smallest true robot-human distance at one instant, m (negative: penetration)."""
    return float(_distances(robot, q, human)[1].distance.min())


def true_distance(robot, q0, qd0, u, human_at, t: float, Ts: float, human0=None) -> float:
    """Smallest true robot-human distance over [t, t + Ts], m, at SUBSTEPS + 1 instants.

    ``human_at`` is called once, with the array of the instants (the scenarios'
    ``state`` takes arrays); a callable of one time only is called once per instant
    instead.  ``human0`` (the human at ``t``, which the caller has already) is used for
    the first instant.  :func:`true_distance_reference` is the same audit one instant at
    a time, the reference the tests compare with.
    """
    taus, half_sq = _instants(float(Ts))
    batch = _batched(human_at, t + taus)
    if batch is None:
        return true_distance_reference(robot, q0, qd0, u, human_at, t, Ts)
    Q = q0 + taus[:, None] * qd0 + half_sq[:, None] * u      # _state_at at every instant
    audit = _instants_function(robot, batch.P0.shape[1])
    axis = audit(Q, batch.P0, batch.P1, None if human0 is None else (human0.P0, human0.P1))
    return float((axis - audit.radii[None, :, None] - batch.radii[None, None, :]).min())


@functools.lru_cache(maxsize=8)
def _instants(Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The audit's offsets ``tau`` in one sample interval (s) and ``_state_at``'s scalar
    ``0.5 tau^2`` of each (s^2), formed once per ``Ts`` (read-only)."""
    taus = Ts * np.arange(SUBSTEPS + 1) / SUBSTEPS
    half_sq = np.array([0.5 * float(tau) ** 2 for tau in taus])
    taus.flags.writeable = half_sq.flags.writeable = False
    return taus, half_sq


class _InstantsAudit:
    """The axis distances of every robot-human capsule pair at the SUBSTEPS + 1 instants
    of one sample interval, in one buffered call of a generated CasADi function (the
    robot's snapshot kinematics and the pairwise distances, mapped over the instants):
    the numbers of :func:`_distances` bit for bit, without its per-instant overhead."""

    def __init__(self, robot, n_human: int) -> None:
        q, P, _ = snapshot_points(robot)
        nc, k = len(robot.capsules), SUBSTEPS + 1
        A = ca.vertcat(P[:, :nc], P[:, nc:2 * nc])           # columns (start; end)
        B = ca.SX.sym("B", 6, n_human)
        one = ca.Function("audit_instant", [q, B], [axis_distances_sx(A, B)])
        fun = compiled_or_interpreted(one.map(k))
        self.radii = np.array([c.radius for c in robot.capsules])     # m
        self._Q = np.zeros((k, robot.n))                       # column-major (n, k)
        self._B = np.zeros((k, n_human, 6))                    # (6, nh k)
        self._out = np.zeros((k, nc, n_human))                 # (nc nh, k)
        self._fun = fun
        self._buf, self._trigger = bind_buffers(fun, (self._Q, self._B), (self._out,))

    def __call__(self, Q: np.ndarray, P0: np.ndarray, P1: np.ndarray,
                 first: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Axis distances (k, nc, nh), m, for joint positions Q (k, n) and the human's
        capsule axes P0, P1 (k, nh, 3); ``first``, the axes (P0, P1) (nh, 3) to use at
        the first instant instead."""
        self._Q[:] = Q
        self._B[..., :3], self._B[..., 3:] = P0, P1
        if first is not None:
            self._B[0, :, :3], self._B[0, :, 3:] = first
        self._trigger()
        return self._out


_AUDITS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _instants_function(robot, n_human: int) -> _InstantsAudit:
    per_robot = _AUDITS.setdefault(robot, {})
    if n_human not in per_robot:
        per_robot[n_human] = _InstantsAudit(robot, n_human)
    return per_robot[n_human]


def _batched(human_at, times: np.ndarray):
    """``human_at(times)`` when it gives a state of every instant, else None (a callable
    of one time; it is then called per instant, where a real error shows)."""
    try:
        batch = human_at(times)
    except (TypeError, ValueError):
        return None
    return batch if np.ndim(getattr(batch, "t", 0.0)) == 1 and hasattr(batch, "at") else None


def true_distance_reference(robot, q0, qd0, u, human_at, t: float, Ts: float) -> float:
    """:func:`true_distance`, one call of ``human_at`` per instant (the reference)."""
    best = np.inf
    for i in range(SUBSTEPS + 1):
        tau = Ts * i / SUBSTEPS
        q, _ = _state_at(q0, qd0, u, tau)
        best = min(best, float(_distances(robot, q, human_at(t + tau))[1].distance.min()))
    return best


def robot_speed(robot, q, qd) -> float:
    """Largest speed of a capsule end point, m/s (the v_r of the ISO audit)."""
    g = robot.snapshot(q)
    return float(row_norms(np.concatenate([g.J0, g.J1]) @ qd).max())


def body_region_mass(capsule: str) -> float:
    """Effective mass (kg) of the body region of a human capsule name (``hand_r``...)."""
    region = capsule.rsplit("_", 1)[0] if capsule.endswith(("_l", "_r")) else capsule
    return BODY_REGION_MASS_KG[region]


def robot_effective_mass(robot, payload_kg: float = 0.0) -> tuple[float, str]:
    """``m_R = M/2 + m_L`` (kg) of ISO/TS 15066 A.3 and where M came from (``"model"``:
    the link masses of the robot file moved by the actuated joints; ``"default"``:
    :data:`DEFAULT_MOVING_MASS_KG`, for a file without masses)."""
    model = robot.model
    actuated = set(robot.selection.joint_ids)
    moving = 0.0
    for j in range(1, model.njoints):
        k = j
        while k > 0 and k not in actuated:
            k = model.parents[k]
        if k > 0:
            moving += float(model.inertias[j].mass)
    if moving > 0.0:
        return 0.5 * moving + payload_kg, "model"
    return 0.5 * DEFAULT_MOVING_MASS_KG + payload_kg, "default"


def contact(robot, q0, qd0, u, human_at, t: float, Ts: float, m_robot: float) -> Contact | None:
    """The audit of a contact within [t, t + Ts] (None when there is none).

    Parameters
    ----------
    robot : robots.Robot
    q0, qd0 : numpy.ndarray
        Joint state at ``t``, rad and rad/s.
    u : numpy.ndarray
        Acceleration applied over the interval, rad/s^2.
    human_at : callable
        ``t -> HumanState``, the true person.
    t, Ts : float
        Start and length of the interval, s.
    m_robot : float
        Effective mass of the robot, kg (:func:`robot_effective_mass`).
    """
    found: list[Contact] = []
    for i in range(SUBSTEPS + 1):
        tau = Ts * i / SUBSTEPS
        q, qd = _state_at(q0, qd0, u, tau)
        h = human_at(t + tau)
        g, d = _distances(robot, q, h)
        if float(d.distance.min()) > 0.0:
            continue
        a, b = np.unravel_index(np.argmin(d.distance), d.distance.shape)
        s, r = float(d.s[a, b]), float(d.t[a, b])
        v_robot = ((1.0 - s) * g.J0[a] + s * g.J1[a]) @ qd
        v_human = (1.0 - r) * h.V0[b] + r * h.V1[b]
        n = d.normal[a, b]
        approach = max(0.0, float(np.dot(v_robot - v_human, n)))
        towards = max(0.0, float(np.dot(v_robot, n)))
        m_h = body_region_mass(h.names[b])
        mu = 1.0 / (1.0 / m_h + 1.0 / m_robot)
        speed = float(np.max(np.linalg.norm(np.concatenate([g.J0, g.J1]) @ qd, axis=-1)))
        found.append(Contact(speed, speed > REST_SPEED_MPS, float(np.linalg.norm(v_robot)),
                             approach, 0.5 * mu * towards ** 2, h.names[b]))
    if not found:
        return None
    worst = max(found, key=lambda c: (c.energy, c.robot_speed))
    return Contact(max(c.robot_speed for c in found), any(c.moving for c in found),
                   max(c.contact_speed for c in found),
                   max(c.approach_speed for c in found), worst.energy, worst.body_region)
