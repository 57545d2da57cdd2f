"""Trajectory scaling along the nominal path: the paper's reference [3] (Ragaglia,
Zanchettin and Rocco, "Safety-aware trajectory scaling for human-robot collaboration with
prediction of human occupancy", ICAR 2015), after its predecessor [2] (Zanchettin and
Rocco, "Path-consistent safety in mixed human-robot collaborative manufacturing
environments", IROS 2013).  docs/reproduction.md gives the readings made here.

The robot keeps the task's nominal geometric path, the straight line in joint space from
where it was when the goal was given to the goal (the paper's Fig. 3),

    q(s) = q_a + s (q_b - q_a),   0 <= s <= 1,

and only chooses the path acceleration ``s''``.  Each step, the largest ``s''`` not above
the nominal one (a time-optimal profile along s within the task's joint limits) such that

* every safety row ``E (q - q_k) <= H`` against the human's swept volumes holds for the
  step *and* for the braking stop after it ([2]: the distance travelled when braking is
  at most the distance to the obstacle), the stop being the one this controller makes
  when it brakes: along the path, at the robot's full deceleration, in whole steps;
* every joint stays within the corrective velocity and acceleration limits
  (``ControllerConfig.corrective_limits``) and the path within [0, 1].

So it follows the nominal profile, slows down, stops, and where the rows demand it moves
back along the path ([2]'s path-consistent reading); when no acceleration satisfies them
it brakes along the path (a fallback in the log).  It never leaves the path: that is what
the hybrid's soft and hard modes add.  The rows are frozen at ``q_k`` like the hybrid's,
so along the path they are intervals of the path displacement, and the choice is exact
(closed form, no optimiser).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .command import Command, Controller, swept_volumes
from .config import ControllerConfig
from .safety import robot_geometry, safety_rows
from .trajectory import TrajectoryGenerator

__all__ = ["JointPath", "ScalingController", "stop_displacement", "step_and_stop",
           "speed_for_displacement", "path_interval"]

#: a row whose path coefficient is below this (m per unit of s) does not depend on s
_FLAT = 1e-9
#: natural frequency of the return to the path after an off-path step (a guard's joint
#: brake), rad/s: slow against 1/Ts so that the discrete loop is well damped
_RETURN_OMEGA = 5.0


@dataclass(frozen=True)
class JointPath:
    """The straight segment from ``start`` to ``goal`` in joint space (rad)."""

    start: np.ndarray
    goal: np.ndarray

    @property
    def delta(self) -> np.ndarray:
        """``goal - start``, rad (dq/ds)."""
        return self.goal - self.start

    @property
    def degenerate(self) -> bool:
        """Start and goal coincide (nothing to travel)."""
        return float(np.max(np.abs(self.delta))) < 1e-9

    def point(self, s: float) -> np.ndarray:
        """``q(s)``, rad."""
        return self.start + s * self.delta

    def project(self, q, qd) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Path coordinates of a joint state: ``s`` (clipped to [0, 1]), ``s'`` (1/s), and
        the off-path position (rad) and velocity (rad/s) residuals."""
        d = self.delta
        dd = float(d @ d)
        s = float(np.clip((np.asarray(q) - self.start) @ d / dd, 0.0, 1.0))
        sd = float(np.asarray(qd) @ d / dd)
        return s, sd, np.asarray(q) - self.point(s), np.asarray(qd) - sd * d

    def limit(self, joint_limit) -> float:
        """The path rate (1/s or 1/s^2) at which the first joint reaches its limit."""
        d = np.abs(self.delta)
        moving = d > 1e-12
        return float(np.min(np.asarray(joint_limit, float)[moving] / d[moving]))


def stop_displacement(v: float, Ts: float, brake: float) -> float:
    """Path displacement of the braking stop from path speed ``v`` (1/s): the steps of
    deceleration ``min(brake, |v| / Ts)`` (1/s^2) the controller applies when it brakes,
    until at rest (signed like ``v``)."""
    speed = abs(v)
    full = np.floor(speed / (brake * Ts) + 1e-12)        # steps at the full deceleration
    rest = max(speed - full * brake * Ts, 0.0)           # the last, partial one
    return float(np.sign(v) * Ts * (full * speed - brake * Ts * full * full / 2 + rest / 2))


def step_and_stop(v: float, sd: float, Ts: float, brake: float) -> float:
    """Path displacement of one step from path speed ``sd`` to ``v`` (constant
    acceleration), then the braking stop (:func:`stop_displacement`).  Strictly
    increasing in ``v``."""
    return Ts * (sd + v) / 2.0 + stop_displacement(v, Ts, brake)


def speed_for_displacement(g: float, sd: float, Ts: float, brake: float) -> float:
    """The end-of-step path speed ``v`` whose :func:`step_and_stop` is ``g`` (its inverse,
    by bisection; +-inf for +-inf)."""
    if not np.isfinite(g):
        return float(g)
    lo, hi = -1.0, 1.0
    while step_and_stop(lo, sd, Ts, brake) > g:
        lo *= 2.0
    while step_and_stop(hi, sd, Ts, brake) < g:
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if step_and_stop(mid, sd, Ts, brake) <= g:
            lo = mid
        else:
            hi = mid
    return lo


def path_interval(c: np.ndarray, h: np.ndarray, s: float) -> tuple[float, float] | None:
    """The path displacements ``g`` with ``c g <= h`` for every row and ``0 <= s + g <= 1``,
    as ``(g_lo, g_hi)``, or None when there is none.

    ``c`` (m per unit of s) is the rows' rate along the path, ``E dq/ds``; ``h`` (m) their
    right-hand sides.  A row with ``c = 0`` that is violated cannot be helped along the
    path (None).
    """
    lo, hi = -s, 1.0 - s
    up, down, flat = c > _FLAT, c < -_FLAT, np.abs(c) <= _FLAT
    if np.any(h[flat] < 0.0):
        return None
    if np.any(up):
        hi = min(hi, float(np.min(h[up] / c[up])))
    if np.any(down):
        lo = max(lo, float(np.max(h[down] / c[down])))
    return (lo, hi) if lo <= hi else None


def _within(u_res: np.ndarray, room: np.ndarray) -> np.ndarray:
    """The return to the path, limited to the room the path acceleration leaves."""
    room = np.maximum(room, 0.0)
    return np.clip(u_res, -room, room)


class ScalingController(Controller):
    """Reference [3] read as trajectory scaling along the nominal path (module notes).

    Modes: ``nominal`` (the nominal path acceleration), ``scaled`` (slower, forward),
    ``stopped`` (at rest, or braking along the path when no acceleration is safe: then
    the step is a fallback), ``retreat`` (moving back along the path).
    """

    name = "scaling"
    modes = ("nominal", "scaled", "stopped", "retreat")

    def __init__(self, robot, cfg: ControllerConfig | None = None) -> None:
        super().__init__(robot, cfg)
        self.v_task, self.a_task = self.cfg.task_limits(robot)
        self.v_corr, self.a_corr = self.cfg.corrective_limits_of(robot)
        self.path: JointPath | None = None
        self._profile: TrajectoryGenerator | None = None

    def reset(self) -> None:
        self.path, self._profile = None, None

    # ---------------------------------------------------------------- the path
    def _path_to(self, q, target) -> JointPath:
        """The path of the current goal: from where the robot was when it was given."""
        target = np.asarray(target, float)
        if self.path is None or not np.array_equal(self.path.goal, target):
            self.path = JointPath(np.asarray(q, float).copy(), target.copy())
            self._profile = None
            if not self.path.degenerate:
                p = self.path
                self._profile = TrajectoryGenerator(
                    [p.limit(self.v_task)], [p.limit(self.a_task)],
                    p.limit(np.broadcast_to(self.cfg.j_max, (self.robot.n,))),
                    a_brake=[p.limit(self.a_corr)])
        return self.path

    def nominal_path_acceleration(self, s: float, sd: float) -> float:
        """The nominal profile's path acceleration over the next step (1/s^2): the
        time-optimal motion to s = 1 at rest within the task's joint limits."""
        return float(self._profile.accelerations([s], [sd], [1.0], self.cfg.Ts, 1)[0, 0])

    def _return_to_path(self, e, ed) -> np.ndarray:
        """Acceleration (rad/s^2) that brings an off-path residual back (zero on the path)."""
        if not (np.any(e) or np.any(ed)):
            return np.zeros_like(e)
        w = _RETURN_OMEGA
        return np.clip(-(w * w) * e - 2.0 * w * ed, -self.a_corr, self.a_corr)

    # ---------------------------------------------------------------- one step
    def command(self, t, q, qd, target, human) -> Command:
        c, robot = self.cfg, self.robot
        t0 = time.perf_counter()
        path = self._path_to(q, target)
        swept, too_fast = swept_volumes(human, c.horizon_s)
        rows = safety_rows(robot_geometry(robot, q), swept.p0, swept.p1, swept.radius, c)
        info = {"swept_distance": rows.min_distance, "human_too_fast": too_fast}
        if path.degenerate:
            return Command(self.brake(qd), "stopped", time.perf_counter() - t0, False, info)
        s, sd, e, ed = path.project(q, qd)
        u_res = self._return_to_path(e, ed)
        Ts, d = c.Ts, path.delta
        brake = path.limit(robot.a_max)              # the stop along the path: full limits
        a_nom = self.nominal_path_acceleration(s, sd)
        # the residual's own motion over the step enters every row as an offset
        h = rows.H - rows.E @ (Ts * ed + 0.5 * Ts * Ts * u_res)
        g = path_interval(rows.E @ d, h, s)
        v_corr, a_corr = path.limit(self.v_corr), path.limit(self.a_corr)
        lo = max(-v_corr, sd - Ts * a_corr)
        hi = min(v_corr, sd + Ts * a_corr)
        if g is not None:
            lo = max(lo, speed_for_displacement(g[0], sd, Ts, brake))
            hi = min(hi, speed_for_displacement(g[1], sd, Ts, brake))
        info.update(s=s, sd=sd, a_nominal=a_nom)
        if g is None or lo > hi + 1e-12:
            # nothing along the path is safe: brake along it
            a = -np.sign(sd) * min(brake, abs(sd) / Ts)
            u = d * a + _within(u_res, robot.a_max - np.abs(d * a))
            info["status"] = "no_safe_acceleration"
            info["fallback"] = "braking"
            return Command(u, "stopped", time.perf_counter() - t0, True, info)
        v = float(np.clip(sd + Ts * a_nom, lo, max(lo, hi)))
        a = (v - sd) / Ts
        u = d * a + _within(u_res, self.a_corr - np.abs(d * a))
        mode = ("nominal" if abs(a - a_nom) <= 1e-9 else "retreat" if v < -1e-9
                else "stopped" if v <= 1e-9 else "scaled")
        info["scale"] = v / (sd + Ts * a_nom) if sd + Ts * a_nom > 1e-12 else None
        return Command(u, mode, time.perf_counter() - t0, False, info)
