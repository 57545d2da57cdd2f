"""Closed-loop runs of a controller on a robot and a scenario, with the safety audit.

Every run puts its controller behind the fault guard (:mod:`.faults`), so that whatever
the controller does (raise, return NaN) the step gets a braking command and a logged
fault.  With ``out``, a run streams one line per step to ``out/steps.jsonl`` as it goes
(:mod:`.stream`) and writes ``metrics.json`` and ``trajectory.npz`` atomically at the end,
also when something outside the controller stops it: a crash keeps what was computed.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robots.human.table import scripted, tabulate
from toolbox.errors import ModelError

from ..command import fallback_kind
from ..config import ControllerConfig, ISOConfig
from ..controllers import CONTROLLERS, check_controller_names
from ..task import PickAndPlace, task_configurations
from .audit import (
    REST_SPEED_MPS,
    SUBSTEPS,
    contact,
    distance_at,
    robot_effective_mass,
    robot_speed,
    true_distance,
)

__all__ = ["RunLog", "StepData", "run", "save", "metrics", "controller_class",
           "true_distance", "robot_speed", "SUBSTEPS"]

log_ = logging.getLogger(__name__)

#: Whether :func:`run` evaluates the scripted person in advance (``human_table``).
HUMAN_TABLE = True


@dataclass
class RunLog:
    """Per-step records of one run (arrays of length steps, q and qd of steps + 1)."""

    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    qd: list = field(default_factory=list)
    u: list = field(default_factory=list)
    mode: list = field(default_factory=list)
    distance: list = field(default_factory=list)
    swept_distance: list = field(default_factory=list)
    s_p: list = field(default_factory=list)
    solve_ms: list = field(default_factory=list)
    step_ms: list = field(default_factory=list)
    fallback: list = field(default_factory=list)
    fallback_kind: list = field(default_factory=list)  # per step: command.fallback_kind
    status: list = field(default_factory=list)
    phase: list = field(default_factory=list)
    faults: list = field(default_factory=list)   # per step: names of faults (faults.py)
    robot_speed: list = field(default_factory=list)  # v_r at the step's start, m/s
    contact: list = field(default_factory=list)  # per step: audit.Contact or None


@dataclass(frozen=True)
class StepData:
    """One control step as :func:`run` hands it to ``on_step``.

    k : step index; t : time, s; q, qd : state at t, rad and rad/s; u : acceleration
    applied over [t, t + Ts), rad/s^2; mode : active mode; human : the human state at t
    the controller was given; distance : smallest true distance over the interval, m;
    phase : current goal; fallback : the safe fallback was applied; info : the
    controller's extras.
    """

    k: int
    t: float
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    mode: str
    human: object
    distance: float
    phase: str
    fallback: bool
    info: dict


def controller_class(controller) -> type:
    """The controller class for a name of :data:`CONTROLLERS`, or ``controller`` itself
    when it is already a controller class (e.g. one of your own)."""
    from toolbox.errors import ModelError

    if isinstance(controller, str):
        check_controller_names([controller])
        return CONTROLLERS[controller]
    if isinstance(controller, type) and callable(getattr(controller, "command", None)):
        return controller
    raise ModelError(f"controller must be a name of {sorted(CONTROLLERS)} or a class with "
                     f"a command(t, q, qd, target, human) method, got {controller!r}")


def run(robot, scenario, controller: str | type = "hybrid", cfg: ControllerConfig | None = None,
        iso: ISOConfig | None = None, t_max: float = 90.0, progress: bool = False,
        controller_options: dict | None = None,
        on_step: Callable[[StepData], None] | None = None,
        faults=None, out: str | Path | None = None,
        human_table: bool | None = None) -> tuple[dict, RunLog]:
    """Run one controller until the task is done or ``t_max`` (s) passes.

    The controller runs behind the fault guard (:func:`.faults.guard`): a step in which
    it raises or returns a non-finite acceleration gets a braking stop and a logged
    fault, and the next step calls it again.  ``faults``, a
    :class:`~problems.manipulator.study.faults.FaultSpec`, also injects faults (None:
    none).

    ``on_step``, if given, is called after every control step with its
    :class:`StepData` (e.g. a live view); it runs outside the timed part of the step, and
    one that raises is logged and not called again (a viewer never stops a run).

    ``controller`` is a name of :data:`CONTROLLERS` or a controller class (constructed
    as ``cls(robot, cfg, **controller_options)``).

    ``out``, a folder, receives one line per step in ``steps.jsonl`` as the run goes,
    then ``metrics.json`` and ``trajectory.npz`` (:func:`save`), also when an exception
    from outside the controller (the scenario, the audit, an interrupt) ends the run
    early: ``metrics["aborted"]`` then names it, and the exception propagates.

    ``human_table`` (default :data:`HUMAN_TABLE`, True): the scripted person is evaluated
    in advance at every control instant and audit sub-step of the run, in a few batched
    calls (:func:`robots.human.table.tabulate`), instead of twice per step; False asks
    the scenario at every step (the reference; the records are the same).  Only a
    scripted motion is tabulated (:func:`robots.human.table.scripted`); any other
    scenario object (a live tracker, a wrapper) is asked at every step.

    Returns
    -------
    metrics : dict
        JSON-ready figures (see :func:`metrics`).
    log : RunLog
        Per-step records.

    Raises
    ------
    ModelError
        ``t_max`` not a finite time > 0 s, or beyond the span over which the scenario's
        motion was checked against its bounds (``checked_until_s``).
    """
    from robots.human.warp import warp

    from .faults import FaultSpec, guard
    from .stream import StepStream

    if isinstance(t_max, bool) or not isinstance(t_max, (int, float, np.number)) \
            or not math.isfinite(t_max) or t_max <= 0:
        raise ModelError(f"t_max is the simulated time limit and must be a finite number of "
                         f"seconds > 0, got {t_max!r}")
    checked = getattr(scenario, "checked_until_s", math.inf)
    if t_max > checked + 1e-9:
        raise ModelError(f"scenario {scenario.name!r} is checked against its speed bounds up "
                         f"to {checked:g} s only (a random scenario's duration); give "
                         f"t_max <= {checked:g} s, or a longer duration")
    cfg = cfg or ControllerConfig()
    iso = iso or ISOConfig()
    faults = faults if faults is not None else FaultSpec()
    ctrl = controller_class(controller)(robot, cfg, **(controller_options or {}))
    name = ctrl.name
    task = PickAndPlace.from_robot(robot, cfg.goal_tolerance, cfg.rest_tolerance)
    q = task_configurations(robot)["pick"].copy()
    qd = np.zeros(robot.n)
    Ts = cfg.Ts
    log = RunLog()
    log.q.append(q.copy())
    log.qd.append(qd.copy())
    steps = max(1, int(round(t_max / Ts)))
    start = _initial_audit(robot, q, scenario.state(0.0))
    _warm_up(ctrl, q, qd, task.target, scenario.state(0.0))
    scenario = warp(scenario, speed=faults.speed)
    if (HUMAN_TABLE if human_table is None else human_table) and scripted(scenario):
        scenario = tabulate(scenario, run_instants(steps, Ts))
    if cfg.shield:              # inside the guard: its braking stops keep the invariant
        from ..shield import shielded

        ctrl = shielded(ctrl, cfg)
    ctrl = guard(ctrl, faults, steps)
    m_robot, mass_source = robot_effective_mass(robot)
    stream = StepStream(Path(out) / "steps.jsonl") if out is not None else None
    aborted = None
    try:
        for k in range(steps):
            t = k * Ts
            human = scenario.state(t)
            t0 = time.perf_counter()
            cmd = ctrl.command(t, q, qd, task.target, human)
            step_ms = (time.perf_counter() - t0) * 1e3
            u = np.clip(cmd.u, -robot.a_max, robot.a_max)
            dist = true_distance(robot, q, qd, u, scenario.state, t, Ts, human)
            v_r = robot_speed(robot, q, qd)
            touch = contact(robot, q, qd, u, scenario.state, t, Ts, m_robot) \
                if dist <= 0.0 else None
            _record(log, t, u, cmd, dist, iso.protective_distance(v_r), step_ms, task.phase,
                    v_r, touch, list(ctrl.step_faults))
            if stream is not None:
                stream.write(log, k)
            if on_step is not None:
                on_step = _call_viewer(on_step, StepData(k, t, q, qd, u, cmd.mode, human, dist,
                                                         task.phase, cmd.fallback, cmd.info))
            q = q + Ts * qd + 0.5 * Ts ** 2 * u
            qd = qd + Ts * u
            log.q.append(q.copy())
            log.qd.append(qd.copy())
            if progress and k % 20 == 0:
                print(f"\r{name:>8} t = {t:5.2f} s  phase {task.phase:<6} mode "
                      f"{cmd.mode:<9} distance {dist:6.3f} m", end="", file=sys.stderr,
                      flush=True)
            if task.update(t + Ts, q, qd):
                break
    except BaseException as err:
        aborted = "interrupted" if isinstance(err, KeyboardInterrupt) else \
            f"{type(err).__name__}: {err}"
        log_.error("%s run stopped at t = %.2f s by %s; the steps so far are kept", name,
                   len(log.t) * Ts, aborted)
        raise
    finally:
        if stream is not None:
            stream.close()
        result = metrics(log, task, ctrl, robot, scenario, cfg)
        result.update(_shield_metrics(ctrl))
        result.update(start, aborted=aborted,
                      audit={"substeps": SUBSTEPS + 1, "rest_speed_mps": REST_SPEED_MPS,
                             "robot_effective_mass_kg": m_robot,
                             "robot_mass_source": mass_source})
        if out is not None:
            save(out, result, log)
    if progress:
        print(file=sys.stderr)
    return result, log


def run_instants(steps: int, Ts: float) -> np.ndarray:
    """Every instant (s) at which a run of ``steps`` control steps asks for the person:
    ``t = k Ts`` and the audit's sub-steps ``t + Ts i / SUBSTEPS`` (the same floating-point
    expressions as the loop and :func:`.audit.true_distance`, so that they are looked up)."""
    taus = Ts * np.arange(SUBSTEPS + 1) / SUBSTEPS
    return np.concatenate([k * Ts + taus for k in range(steps)])


def _initial_audit(robot, q, human) -> dict:
    """The distance at t = 0; a person already in contact is accepted with a warning
    (the scenario is the world, not an input error) and reported."""
    d0 = distance_at(robot, q, human)
    if d0 <= 0.0:
        log_.warning("the person is in contact with the robot at t = 0 (distance %.3f m): "
                     "no controller can avoid that contact; it is counted in the metrics "
                     "(initial_contact)", d0, extra={"console": True})
    return {"initial_contact": d0 <= 0.0, "initial_distance_m": d0}


def _call_viewer(on_step, data: StepData):
    """``on_step(data)``; a callback that raises is logged and dropped (returns None)."""
    try:
        on_step(data)
    except Exception as err:  # noqa: BLE001 - a viewer must not stop the run
        log_.error("t=%.2f s: on_step raised %s: %s; not called again", data.t,
                   type(err).__name__, err)
        return None
    return on_step


def _warm_up(ctrl, q, qd, target, human) -> None:
    """Build what the first control step would build (generated functions), untimed, as
    a real controller does at start-up; the controller is reset afterwards.  A controller
    that fails here fails in the first step too, where the guard handles it."""
    try:
        ctrl.command(0.0, q, qd, target, human)
    except Exception as err:  # noqa: BLE001 - the guarded first step reports it
        log_.warning("warm-up step raised %s: %s", type(err).__name__, err)
    ctrl.reset()


def _record(log: RunLog, t, u, cmd, dist, s_p, step_ms, phase, v_r, touch, faults) -> None:
    log.t.append(t)
    log.u.append(u)
    log.mode.append(cmd.mode)
    log.distance.append(dist)
    log.swept_distance.append(cmd.info.get("swept_distance", np.nan))
    log.s_p.append(s_p)
    log.solve_ms.append(cmd.solve_time_s * 1e3)
    log.step_ms.append(step_ms)
    log.fallback.append(cmd.fallback)
    log.fallback_kind.append(fallback_kind(cmd))
    log.status.append(cmd.info.get("status", ""))
    log.phase.append(phase)
    log.robot_speed.append(v_r)
    log.contact.append(touch)
    log.faults.append(faults)


def _stats(values, qs=(50, 90, 99, 100)) -> dict:
    a = np.asarray(values, float)
    names = {50: "median", 90: "p90", 99: "p99", 100: "max"}
    return {names[q]: (float(np.percentile(a, q)) if a.size else None) for q in qs}


def contact_metrics(contacts: list) -> dict:
    """The ISO/TS 15066 distinction of a run's contact steps (``RunLog.contact``): steps
    with the robot moving and at rest, the largest robot speed, contact-point speed,
    approach speed and energy at a contact (None without contacts), and the steps per
    body region."""
    touches = [c for c in contacts if c is not None]
    regions: dict[str, int] = {}
    for c in touches:
        regions[c.body_region] = regions.get(c.body_region, 0) + 1

    def largest(attr):
        return max(getattr(c, attr) for c in touches) if touches else None

    return {"contacts_moving": sum(c.moving for c in touches),
            "contacts_at_rest": sum(not c.moving for c in touches),
            "contact_robot_speed_max_mps": largest("robot_speed"),
            "contact_point_speed_max_mps": largest("contact_speed"),
            "contact_approach_speed_max_mps": largest("approach_speed"),
            "contact_energy_max_j": largest("energy"),
            "contact_body_regions": dict(sorted(regions.items()))}


def metrics(log: RunLog, task: PickAndPlace, ctrl, robot, scenario,
            cfg: ControllerConfig) -> dict:
    """The figures of one run (the keys of metrics.json)."""
    steps = len(log.t)
    modes = list(ctrl.modes)
    if "fallback" in log.mode and "fallback" not in modes:
        modes.append("fallback")
    frac = {m: (sum(1 for x in log.mode if x == m) / steps if steps else 0.0) for m in modes}
    dist = np.asarray(log.distance)
    below = np.asarray(log.distance) < np.asarray(log.s_p)
    solve = [s for s in log.solve_ms if s > 0] or [0.0]
    return {
        "controller": ctrl.name,
        "robot": robot.name,
        "scenario": scenario.name,
        "backend": cfg.backend if ctrl.name == "hybrid" else None,
        "completed": task.done,
        "task_time_s": _seconds(task.reached_at[-1]) if task.done else None,
        "goal_times_s": [_seconds(t) for t in task.reached_at],
        "steps": steps,
        "mode_fraction": frac,
        "min_distance_m": float(dist.min()) if steps else None,
        "contacts": int(np.sum(dist <= 0.0)),
        **contact_metrics(log.contact),
        "time_below_sp_s": _seconds(np.sum(below) * cfg.Ts),
        "solve_time_ms": _stats(solve),
        "step_time_ms": _stats(log.step_ms, (50, 99, 100)),
        "fallbacks": int(np.sum(log.fallback)),
        "fallback_kinds": _fallback_kinds(log.fallback_kind),
        "faults": _fault_counts(log.faults),
        "human_speed_ratio_max": getattr(ctrl, "max_speed_ratio", None),
        "Ts": cfg.Ts,
        "N": cfg.N,
    }


def _fallback_kinds(kinds: list) -> dict:
    """Fallback steps per kind (:data:`..command.FALLBACK_KINDS`), the kinds that occur."""
    counts: dict[str, int] = {}
    for kind in kinds:
        if kind:
            counts[kind] = counts.get(kind, 0) + 1
    return dict(sorted(counts.items()))


def _seconds(t: float) -> float:
    """A time on the sample grid without the float noise of ``k * Ts`` (12.9, not
    12.900000000000002): rounded to the nanosecond."""
    return round(float(t), 9)


def _shield_metrics(ctrl) -> dict:
    from ..shield.wrapper import shield_metrics

    return shield_metrics(ctrl)


def _fault_counts(step_faults) -> dict:
    from .faults import fault_counts

    return fault_counts(step_faults)


def save(out: Path, metrics_: dict, log: RunLog) -> None:
    """Write metrics.json and trajectory.npz into ``out``, each atomically (a reader
    sees the old file or the new one, never a torn one)."""
    from .records import write_atomic
    from .stream import savez_atomic

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    steps = len(log.t)
    touch = log.contact + [None] * (steps - len(log.contact))
    savez_atomic(out / "trajectory.npz", time=np.asarray(log.t), q=np.asarray(log.q),
                 qdot=np.asarray(log.qd), u=np.asarray(log.u), modes=np.asarray(log.mode),
                 distances=np.asarray(log.distance),
                 swept_distances=np.asarray(log.swept_distance),
                 s_p=np.asarray(log.s_p), solve_ms=np.asarray(log.solve_ms),
                 step_ms=np.asarray(log.step_ms), fallback=np.asarray(log.fallback),
                 phase=np.asarray(log.phase), robot_speed=np.asarray(log.robot_speed),
                 contact_robot_speed=np.array([np.nan if c is None else c.robot_speed
                                               for c in touch]),
                 contact_energy=np.array([np.nan if c is None else c.energy for c in touch]),
                 faults=np.asarray([";".join(f) for f in log.faults]))
    write_atomic(out / "metrics.json", json.dumps(metrics_, indent=2))
