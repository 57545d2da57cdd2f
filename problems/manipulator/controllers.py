"""The controllers compared on the manipulator: hybrid MPC (the paper), trajectory
scaling along the nominal path (its reference [3], :mod:`.scaling`), the hybrid's cost and
corrective freedom one step ahead (``one_step``, the myopic ablation), ISO/TS 15066 speed
and separation monitoring, and the nominal trajectory that ignores the human.

Every controller maps (t, q, qd, target, human state) to a joint acceleration held over
the next sample interval, with the mode it used (:class:`~.command.Command`).  None of
them sees the human's future.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from toolbox.errors import ModelError
from toolbox.geometry import fast_pairwise_capsule_distance
from toolbox.solution import Status

from .avoidance import OneStepAvoidance
from .command import Command, Controller, human_bounds, swept_volumes
from .config import ControllerConfig, ISOConfig
from .hybrid_model import (
    BRAKING_PARAMETERS,
    MODES,
    applied_acceleration,
    manipulator_mpc,
    nominal_is_safe,
    stage_mode,
)
from .safety import (
    braking_first_rows,
    braking_terminal_rows,
    reach_growth,
    robot_geometry,
    safety_rows,
    stagewise_bounds,
)
from .safety_field import dodge_configuration
from .scaling import ScalingController
from .shield.braking import lipschitz_radii
from .trajectory import TrajectoryGenerator

__all__ = ["Command", "Controller", "human_bounds", "swept_volumes", "NominalController",
           "HybridController", "OneStepController", "ScalingController", "SSMController",
           "CONTROLLERS", "RENAMED", "check_controller_names"]

log = logging.getLogger(__name__)


class NominalController(Controller):
    """The nominal trajectory, ignoring the human."""

    name = "nominal"
    modes = ("nominal",)

    def command(self, t, q, qd, target, human) -> Command:
        return Command(self.nominal(q, qd, target)[0], "nominal")


class HybridController(Controller):
    """The paper's hybrid MPC: nominal, soft (safety field dodge) and hard (free f) modes.

    Parameters
    ----------
    robot : robots.Robot
    cfg : ControllerConfig
    solver_fault : callable ``step -> bool``, optional
        Fault injection: when it returns True the solve is treated as failed.
    mpc_options : dict
        Passed to :class:`toolbox.mpc.HybridMPC` (formulation, presolve...).
    """

    name = "hybrid"
    modes = MODES

    def __init__(self, robot, cfg: ControllerConfig | None = None, solver_fault=None,
                 **mpc_options) -> None:
        super().__init__(robot, cfg)
        c = self.cfg
        if c.compiled:
            mpc_options = {"compiled": True, **mpc_options}
        # the corrective limits bound qd at every stage and the hard acceleration f
        v_lim, a_lim = c.corrective_limits_of(robot)
        self.mpc = manipulator_mpc(robot.q_lower, robot.q_upper, v_lim, a_lim, c,
                                   a_brake=robot.a_max, **mpc_options)
        # lever-arm bounds of the braking terminal row: the shield's own (Lemma 2)
        self.rho = lipschitz_radii(robot) if c.braking_terminal or c.braking_first \
            else None
        self.recovery = manipulator_mpc(robot.q_lower, robot.q_upper, v_lim, a_lim, c,
                                        recovery=True, a_brake=robot.a_max, **mpc_options)
        self.dodge_tga = TrajectoryGenerator(v_lim * c.dodge_scale, a_lim * c.dodge_scale,
                                             c.j_max, a_brake=robot.a_max)
        self.v_lim, self.a_lim = v_lim, a_lim
        self.avoidance = OneStepAvoidance(robot, c, c.max_pairs)
        self.solver_fault = solver_fault
        self.steps = 0

    def reset(self) -> None:
        self.mpc.reset()
        self.recovery.reset()
        self.steps = 0

    def command_replaced(self, u) -> None:
        """Told that this step's command was not applied, ``u`` (rad/s^2) was (a shield's
        braking): forget the plan the MIQP memory assumes applied (the switching
        penalty's previous binaries, the shifted warm start, the solver's memory).
        A braking stop is none of eq. 5's modes, so there is nothing to re-seed with."""
        self.mpc.reset()
        self.recovery.reset()

    def _ee_of(self, target) -> np.ndarray:
        """The end effector's position at ``target`` (m), kept while the target's value
        rounded to 12 decimals is the same (a target of the same bytes as the last one is
        recognised without rounding)."""
        raw = np.asarray(target, float).tobytes()
        if raw == getattr(self, "_ee_raw", None):
            return self._ee_target
        key = tuple(np.round(target, 12))
        if getattr(self, "_ee_key", None) != key:
            self._ee_key, self._ee_target = key, self.robot.snapshot(target).ee_position
        self._ee_raw = raw
        return self._ee_target

    def parameters(self, q, qd, target, human) -> tuple[dict, dict, object]:
        """The MIQP parameters of this step, diagnostics, and the safety rows."""
        c, robot = self.cfg, self.robot
        stagewise = c.stagewise_swept or c.braking_terminal
        swept, too_fast = swept_volumes(human, c.horizon_s, allow_shift=not stagewise)
        geo = robot_geometry(robot, q)
        rows = self.safety_rows(q, geo, swept)
        H = rows.H
        if stagewise:
            v_max, _ = human_bounds(human)
            times = c.Ts * np.arange(1, c.N + 1) * (c.horizon_s / (c.N * c.Ts))
            H = stagewise_bounds(rows, swept.growth,
                                 reach_growth(human.V0, human.V1, v_max, human.a_max, times))
        u_nom = self.nominal(q, qd, target)
        q_ev = self.dodge(q, qd, target, geo, rows, swept)
        u_dodge = self.dodge_tga.accelerations(q, qd, q_ev, c.Ts, c.N)
        params = {"u_nom": u_nom, "u_dodge": u_dodge, "q_f": target, "q_now": q,
                  "E": rows.E, "H": H}
        if c.braking_terminal:
            v_cap, _ = human_bounds(human)
            brk = braking_terminal_rows(rows, H[-1], self.rho, self.v_lim, robot.a_max,
                                        np.broadcast_to(v_cap, (len(human.radii),)))
            params.update(K_brake=brk.K, vh_brake=brk.vh, H_brake=brk.H)
        if c.braking_first:
            params.update(self._braking_first(q, qd, geo, human, u_nom, u_dodge))
        if c.gate_corrective:
            params["allow"] = 0.0 if nominal_is_safe(q, qd, u_nom, rows.E, H, c.Ts) else 1.0
        info = {"swept_distance": rows.min_distance, "pairs": int(len(rows.pairs)),
                "q_ev": q_ev, "human_too_fast": too_fast}
        return params, info, rows

    def _braking_first(self, q, qd, geo, human, u_nom, u_dodge) -> dict:
        """Parameters of the first-step braking row: rows against the occupancy one
        sample interval ahead (unshifted capsules grown by the reach within Ts), and the
        speeds the first step can reach (any of eq. 5's modes: the nominal or dodge
        acceleration, or |f| <= a_lim)."""
        c, robot = self.cfg, self.robot
        v_max, _ = human_bounds(human)
        ahead, _ = swept_volumes(human, c.Ts, allow_shift=False)
        rows = self.safety_rows(q, geo, ahead)
        qd0 = np.clip(qd, -self.v_lim, self.v_lim)
        u_lo = np.minimum(np.minimum(u_nom[0], u_dodge[0]), -self.a_lim)
        u_hi = np.maximum(np.maximum(u_nom[0], u_dodge[0]), self.a_lim)
        lo = np.clip(qd0 + c.Ts * u_lo, -self.v_lim, self.v_lim)
        hi = np.clip(qd0 + c.Ts * u_hi, -self.v_lim, self.v_lim)
        brk = braking_first_rows(rows, self.rho, lo, hi, robot.a_max,
                                 np.broadcast_to(v_max, (len(human.radii),)), c.N)
        return brk.parameters()

    def safety_rows(self, q, geo, swept):
        """The safety rows at ``q`` against the swept capsules (a hook: the exported
        controller computes them in C, problems.manipulator.exported)."""
        return safety_rows(geo, swept.p0, swept.p1, swept.radius, self.cfg)

    def dodge(self, q, qd, target, geo, rows, swept) -> np.ndarray:
        """The dodge configuration q_ev (eq. 4, rad; a hook like :meth:`safety_rows`:
        the exported controller computes it in C)."""
        return dodge_configuration(q, qd, geo.ee_position, self._ee_of(target),
                                   geo.ee_jacobian, geo, rows, self.robot.q_lower,
                                   self.robot.q_upper, self.cfg)

    def evasive(self, q, qd, target, rows) -> tuple[np.ndarray, bool]:
        """The one-step evasive acceleration (rad/s^2) and whether its QP was solved
        (a hook like :meth:`safety_rows`)."""
        return self.avoidance(q, qd, target, rows)

    def command(self, t, q, qd, target, human) -> Command:
        c = self.cfg
        params, info, rows = self.parameters(q, qd, target, human)
        x0 = np.concatenate([np.clip(q, self.robot.q_lower, self.robot.q_upper),
                             np.clip(qd, -self.v_lim, self.v_lim)])
        self.steps += 1
        if self.solver_fault is not None and self.solver_fault(self.steps):
            info["status"] = "injected_fault"
            log.warning("t=%.2f s: solver fault injected; braking", t)
            self.mpc.reset()
            info["fallback"] = "braking"
            return Command(self.brake(qd), "fallback", 0.0, True, info)
        u_vec, sol = self.mpc.step(x0, params, **c.solve_limits())
        info["status"] = sol.status.value
        info["nodes"] = sol.nodes
        if sol.status is Status.OPTIMAL:
            return _mpc_command(sol, params, sol.solve_time_s, False, info)
        if sol.status is Status.TIME_LIMIT_FEASIBLE:
            # an incumbent satisfies every row, safety included: apply it, flag it
            log.warning("t=%.2f s: MIQP over its time budget; applying the incumbent", t)
            info["fallback"] = "incumbent"
            return _mpc_command(sol, params, sol.solve_time_s, True, info)
        return self._fallback(t, x0, q, qd, target, params, rows, sol, info)

    def _fallback(self, t, x0, q, qd, target, params, rows, sol, info) -> Command:
        """No MIQP answer within the hard safety rows (the clearance is already below the
        margin, or the solver failed): the recovery MIQP with slacked rows, else the
        one-step evasive QP (not with ``braking_first``), else a braking stop."""
        if sol.status is Status.INFEASIBLE:
            self.recovery.memory = self.mpc.memory
            if "allow" in params:
                params = dict(params, allow=1.0)
            # the recovery problem has no braking terminal row (the shield, if any, guards)
            params = {k: v for k, v in params.items() if k not in BRAKING_PARAMETERS}
            _, rec = self.recovery.step(x0, params, **self.cfg.solve_limits())
            if rec.status is Status.OPTIMAL:
                info["status"] = info["fallback"] = "recovery"
                info["slack_m"] = float(np.max(rec.variables["slack"]))
                self.mpc.memory = self.recovery.memory
                return _mpc_command(rec, params, sol.solve_time_s + rec.solve_time_s, True,
                                    info)
        if self.cfg.braking_first:
            # the evasive step knows no braking row: no first command keeps it, so stop
            log.warning("t=%.2f s: MIQP %s (%s), no first command keeps the first-step "
                        "braking row; braking", t, sol.status.value, sol.message)
            info["fallback"] = "braking"
            return Command(self.brake(qd), "fallback", sol.solve_time_s, True, info)
        u, ok = self.evasive(q, qd, target, rows)
        what = "one-step evasive correction" if ok else "braking"
        log.warning("t=%.2f s: MIQP %s (%s); %s", t, sol.status.value, sol.message, what)
        info["fallback"] = "evasive" if ok else "braking"
        return Command(u if ok else self.brake(qd), "fallback", sol.solve_time_s, True, info)


def _mpc_command(sol, params, solve_time_s: float, fallback: bool, info: dict) -> Command:
    """The command of an MIQP answer: eq. 5's acceleration and the mode at stage 0."""
    return Command(applied_acceleration(sol.variables, params["u_nom"], params["u_dodge"]),
                   stage_mode(sol.variables), solve_time_s, fallback, info)


class OneStepController(Controller):
    """The hybrid's cost and corrective freedom one step ahead (the myopic ablation):
    nominal mode, and when the next step would violate a safety row (eq. 2), an avoidance
    mode whose corrective acceleration solves the one-step QP of :mod:`.avoidance` with
    the hybrid's own weights, free to leave the nominal path.

    The paper's reading of its reference [3] ("a corrective trajectory ... to dodge the
    human and, at the same time, keep driving the manipulator to the desired target",
    "[3] looks only one-step ahead"); the reading by [3]'s title, trajectory scaling
    along the nominal path, is :class:`~.scaling.ScalingController`.
    """

    name = "one_step"
    modes = ("nominal", "avoidance")

    def __init__(self, robot, cfg: ControllerConfig | None = None) -> None:
        super().__init__(robot, cfg)
        # "target": the hybrid's weights one step ahead; "nominal": least correction
        self.avoidance = OneStepAvoidance(robot, self.cfg, self.cfg.max_pairs,
                                          least_correction=self.cfg.one_step_objective
                                          == "nominal")

    def command(self, t, q, qd, target, human) -> Command:
        c, robot = self.cfg, self.robot
        swept, _ = swept_volumes(human, c.horizon_s)
        geo = robot_geometry(robot, q)
        rows = safety_rows(geo, swept.p0, swept.p1, swept.radius, c)
        u_nom = self.nominal(q, qd, target)[0]
        info = {"swept_distance": rows.min_distance}
        if nominal_is_safe(q, qd, u_nom[None], rows.E, rows.H, c.Ts):   # one step ahead
            return Command(u_nom, "nominal", 0.0, False, info)
        t0 = time.perf_counter()
        sol = self.avoidance.solve(q, qd, target, rows, u_ref=u_nom)
        dt = time.perf_counter() - t0
        info["status"] = sol.status.value
        if sol.status is not Status.OPTIMAL:
            log.warning("t=%.2f s: one_step avoidance QP %s (%s); braking", t,
                        sol.status.value, sol.message)
            info["fallback"] = "braking"
            return Command(self.brake(qd), "avoidance", dt, True, info)
        return Command(sol.x[:robot.n], "avoidance", dt, False, info)


class SSMController(Controller):
    """ISO/TS 15066 speed and separation monitoring on the nominal path: the task speed is
    scaled down with the separation, and below the protective separation distance S_p
    (at zero robot speed) the robot makes a protective stop."""

    name = "ssm"
    modes = ("nominal", "scaled", "stopped")

    def __init__(self, robot, cfg: ControllerConfig | None = None,
                 iso: ISOConfig | None = None) -> None:
        super().__init__(robot, cfg)
        self.iso = iso or ISOConfig()
        self.v_task = robot.v_max * self.cfg.v_task_scale
        self.a_task = robot.a_max * self.cfg.a_task_scale

    def command(self, t, q, qd, target, human) -> Command:
        c, iso = self.cfg, self.iso
        geo = self.robot.snapshot(q)
        sep = float(np.min(fast_pairwise_capsule_distance(geo.P0, geo.P1, geo.radii, human.P0,
                                                     human.P1, human.radii).distance))
        info = {"separation": sep}
        if sep <= iso.protective_distance(0.0):
            return Command(self.brake(qd), "stopped", 0.0, False, info)
        v_allow = _allowed_speed(sep, iso)
        J0, J1 = geo.J0, geo.J1
        # Cartesian speed of the fastest capsule end at full task speed (upper bound)
        v_full = float(np.max(np.abs(np.concatenate([J0, J1])) @ self.v_task))
        scale = min(1.0, v_allow / max(v_full, 1e-9))
        if scale >= 1.0:
            return Command(self.nominal(q, qd, target)[0], "nominal", 0.0, False, info)
        # the scaled limit may be below the current speed: the generator brakes down to it
        tga = TrajectoryGenerator(np.maximum(self.v_task * scale, 1e-4), self.a_task, c.j_max,
                                  a_brake=self.robot.a_max)
        u = tga.accelerations(q, qd, target, c.Ts, 1)[0]
        info["scale"] = scale
        return Command(u, "scaled", 0.0, False, info)


def _allowed_speed(sep: float, iso: ISOConfig) -> float:
    """Largest robot speed v with S_p(v) <= sep (S_p is increasing in v), m/s."""
    lo, hi = 0.0, 10.0
    if iso.protective_distance(hi) <= sep:
        return hi
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if iso.protective_distance(mid) <= sep else (lo, mid)
    return lo


CONTROLLERS = {"hybrid": HybridController, "scaling": ScalingController,
               "one_step": OneStepController, "ssm": SSMController,
               "nominal": NominalController}
"""The compared controllers by name (the order of ``hmpc compare``)."""

#: former controller names, and what to use instead
RENAMED = {"baseline": "'one_step' (the hybrid's cost and corrective freedom one step "
                       "ahead, its myopic ablation; the former 'baseline'), or 'scaling' "
                       "(the paper's reference [3] read as trajectory scaling along the "
                       "nominal path)"}


def check_controller_names(names) -> None:
    """Refuse names that are not in :data:`CONTROLLERS`, saying what a former name
    (:data:`RENAMED`) is called now.

    Raises
    ------
    ModelError
        For an unknown or renamed controller, or no name at all.
    """
    names = list(names)
    if not names:
        raise ModelError(f"no controller given; use some of {list(CONTROLLERS)}")
    for name in names:
        if name in RENAMED:
            raise ModelError(f"controller {name!r} was renamed: use {RENAMED[name]}")
    unknown = sorted(set(names) - set(CONTROLLERS))
    if unknown:
        raise ModelError(f"unknown controller(s) {unknown}; use some of {list(CONTROLLERS)}")
