"""Fault injection for the manipulator loop, and the guard that keeps the loop running.

A :class:`FaultSpec` says which faults a run suffers; :func:`guard` wraps a controller so
that, whatever happens, every step returns a finite acceleration and a list of what went
wrong.  The guard is what a real cell puts between its sensors, its solver and its drives.

Injected faults (the harness does them; the controller is not told):

``solver_failure``
    The hybrid's MIQP (or one_step's avoidance QP) returns a solver error.
``solver_timeout``
    The same solve runs out of its time budget with no incumbent.
``measurement_nan``
    The human measurement arrives with NaN entries (some capsules).
``measurement_missing``
    No human measurement this step.
``occlusion``
    For a window of time the tracker keeps reporting the person where it last saw them,
    at rest, and flags nothing; at the end of the window the person appears where they
    really are, possibly close to the robot.
``blackout``
    For a window of time there is no measurement at all (a sensor that dropped out).
speed factor
    The scenario is played faster than scripted (:mod:`robots.human.warp`), so the person
    may exceed the speed and acceleration bounds the controller assumes.

Responses of the guard (also logged, one name per step it applies to):

``held_measurement``
    A NaN or missing measurement is replaced by the last valid one, grown by how far the
    person can have moved since (see :func:`hold`); the controller runs on it as usual.
``stale_brake``
    No valid measurement for longer than ``FaultSpec.max_hold_s``, or none yet: a braking
    stop until a valid one arrives.
``human_jump``
    A measurement moved farther since the previous one than the speed bound allows (the
    appearance after an occlusion); it is used as it is, being the best knowledge.
``human_too_fast``
    The measured speed is above the assumed bound; the controllers enlarge their swept
    volumes to the measured speed (``controllers.human_bounds``).
``controller_error``, ``nonfinite_command``
    The controller raised, or returned a non-finite acceleration: braking stop, the
    controller's memory is reset, and the next step tries again.

The guard's own fallback (:meth:`FaultGuard.fallback`) is the controller's maximal
braking stop.  The fallback on solver faults is the controller's own chain (hybrid: the
one-step evasive QP, else braking; one_step: braking), flagged as a fallback in the log.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, replace

import numpy as np

from toolbox.errors import ModelError
from toolbox.geometry.swept import reach_bound, row_norms
from toolbox.solution import Solution, Status

from ..controllers import Command

log = logging.getLogger(__name__)

#: the status a solve reports under each injected solver fault
_INJECTED = {"solver_failure": Status.SOLVER_ERROR,
             "solver_timeout": Status.TIME_LIMIT_NO_INCUMBENT}

__all__ = ["FaultSpec", "FaultGuard", "guard", "hold", "INJECTED", "RESPONSES"]

INJECTED = ("solver_failure", "solver_timeout", "measurement_nan", "measurement_missing",
            "occlusion", "blackout")
RESPONSES = ("held_measurement", "stale_brake", "human_jump", "human_too_fast",
             "controller_error", "nonfinite_command")


@dataclass(frozen=True)
class FaultSpec:
    """Faults of one run.

    Attributes
    ----------
    seed : int
        Seed of the random fault steps (same seed, same steps).
    solver_failure, solver_timeout : float
        Fraction of steps, in [0, 1], whose solve fails or times out.
    measurement_nan, measurement_missing : float
        Fraction of steps, in [0, 1], whose human measurement has NaNs or is missing.
    burst : int
        Measurement faults come in bursts of this many consecutive steps (>= 1).
    occlusion : tuple of two floats or None
        ``(start, length)``, s of run time: the tracker holds a stale, unflagged track.
    blackout : tuple of two floats or None
        ``(start, length)``, s of run time: no measurement at all.
    speed : float
        Playback speed of the scenario, > 0 (> 1: the person may exceed the bounds).
    max_hold_s : float
        Longest time, s, a last valid measurement is held and grown before braking.
    """

    seed: int = 0
    solver_failure: float = 0.0
    solver_timeout: float = 0.0
    measurement_nan: float = 0.0
    measurement_missing: float = 0.0
    burst: int = 1
    occlusion: tuple[float, float] | None = None
    blackout: tuple[float, float] | None = None
    speed: float = 1.0
    max_hold_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("solver_failure", "solver_timeout", "measurement_nan",
                     "measurement_missing"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
                raise ModelError(f"fault {name} is a fraction of the steps and must be in "
                                 f"[0, 1], got {v!r}")
        if isinstance(self.burst, bool) or not isinstance(self.burst, (int, np.integer)) \
                or self.burst < 1:
            raise ModelError(f"fault burst must be a whole number of steps >= 1, got "
                             f"{self.burst!r}")
        if not isinstance(self.speed, (int, float)) or not 0.0 < self.speed <= 5.0:
            raise ModelError(f"fault speed is a playback factor in (0, 5], got {self.speed!r}")
        if not isinstance(self.max_hold_s, (int, float)) or not self.max_hold_s >= 0.0:
            raise ModelError(f"max_hold_s must be a time >= 0 s, got {self.max_hold_s!r}")
        for name in ("occlusion", "blackout"):
            window = getattr(self, name)
            if window is None:
                continue
            w = tuple(window)
            if len(w) != 2 or not all(np.isfinite(x) for x in w) or w[0] < 0 or w[1] <= 0:
                raise ModelError(f"fault {name} must be (start, length) in s with start "
                                 f">= 0 and length > 0, got {window!r}")
            object.__setattr__(self, name, (float(w[0]), float(w[1])))

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        d = asdict(self)
        for name in ("occlusion", "blackout"):
            d[name] = list(getattr(self, name)) if getattr(self, name) else None
        return d


def _schedule(rng: np.random.Generator, steps: int, rate: float, burst: int) -> np.ndarray:
    """Boolean per step: bursts of ``burst`` steps starting at random, about ``rate`` of all."""
    out = np.zeros(steps, dtype=bool)
    if rate <= 0.0 or steps == 0:
        return out
    starts = np.flatnonzero(rng.random(steps) < min(1.0, rate / burst))
    for k in starts:
        out[k:k + burst] = True
    return out


def hold(last, elapsed: float, horizon: float):
    """The last valid human state, grown to contain the person ``elapsed`` s later.

    Every point of a capsule has moved at most ``reach = min(|v| e + a e^2/2, v_max e)``
    since (``e`` = ``elapsed``), so the capsule grown by it contains the person now.  Its
    velocity is unknown but within ``a_max e`` of the held one, which over the
    controller's swept-volume ``horizon`` moves a point by at most ``a_max e horizon``
    more than the held velocity predicts; that is added too.  Positions and velocities
    stay those of the held measurement, so the swept volumes the controllers build from
    the result contain the person over their horizon as long as the bounds hold.

    Parameters
    ----------
    last : HumanState
        Last valid measurement.
    elapsed : float
        Time since it was taken, s.
    horizon : float
        The controller's swept-volume horizon, s.
    """
    s0, s1 = row_norms(last.V0), row_norms(last.V1)
    r0, _ = reach_bound(s0, elapsed, last.v_max, last.a_max)
    r1, _ = reach_bound(s1, elapsed, last.v_max, last.a_max)
    grow = np.maximum(r0, r1) + last.a_max * elapsed * horizon
    return replace(last, radii=last.radii + grow)


def _valid(human) -> bool:
    if human is None:
        return False
    values = np.concatenate([np.ravel(getattr(human, k)) for k in ("P0", "P1", "V0", "V1",
                                                                   "radii")])
    return bool(np.isfinite(values).all())


class FaultGuard:
    """A controller behind a measurement filter, with solver faults and a safety net.

    Same interface as the controllers (``command``, ``reset``, ``name``, ``modes``);
    after each :meth:`command`, :attr:`step_faults` lists what went wrong in that step.
    Build it with :func:`guard`.
    """

    def __init__(self, ctrl, spec: FaultSpec, steps: int) -> None:
        self.ctrl, self.spec = ctrl, spec
        self.name, self.modes = ctrl.name, ctrl.modes
        self.Ts = ctrl.cfg.Ts
        self.horizon = ctrl.cfg.horizon_s
        rng = np.random.default_rng(spec.seed)
        n = steps + 1
        self._sched = {k: _schedule(rng, n, getattr(spec, k), 1 if k.startswith("solver")
                                    else spec.burst) for k in INJECTED[:4]}
        self._rng = rng
        self._install_solver_faults()
        self.step_faults: list[str] = []
        self.max_speed_ratio = 0.0
        self.reset()

    # ------------------------------------------------------------------ solver faults
    def _solver_fault(self) -> str | None:
        for kind in ("solver_failure", "solver_timeout"):
            if self._sched[kind][min(self._k, len(self._sched[kind]) - 1)]:
                return kind
        return None

    def _install_solver_faults(self) -> None:
        """Wrap the controller's solver call on this instance (nothing else changes)."""
        if self.spec.solver_failure == 0.0 and self.spec.solver_timeout == 0.0:
            return
        ctrl = self.ctrl
        if hasattr(ctrl, "mpc"):                      # hybrid: the MIQP of each step
            real = ctrl.mpc.step

            def step(x0, params=None, **kw):
                kind = self._solver_fault()
                if kind is None:
                    return real(x0, params, **kw)
                self.step_faults.append(kind)
                n = sum(v.size for v in ctrl.mpc.system.applied_inputs)
                return np.full(n, np.nan), Solution(_INJECTED[kind], backend=ctrl.cfg.backend,
                                                    message=f"injected {kind}")

            ctrl.mpc.step = step
        elif hasattr(ctrl, "avoidance"):              # one_step: its one-step QP
            qp = ctrl.avoidance
            real_qp = qp.solve

            def solve(*args, **kw):
                kind = self._solver_fault()
                if kind is None:
                    return real_qp(*args, **kw)
                self.step_faults.append(kind)
                return Solution(_INJECTED[kind], backend=qp.backend, message=f"injected {kind}")

            qp.solve = solve
        # ssm and nominal solve nothing: solver faults cannot happen to them

    # ------------------------------------------------------------------ measurements
    def _measure(self, t: float, human):
        """What the sensor delivers at ``t`` for the true state ``human``."""
        k = self._k
        occ, dark = self.spec.occlusion, self.spec.blackout
        if dark is not None and dark[0] <= t + 1e-9 < dark[0] + dark[1]:
            self.step_faults.append("blackout")
            return None
        if occ is not None and occ[0] <= t + 1e-9 < occ[0] + occ[1]:
            if self._occluded is None:
                self._occluded = replace(human, V0=np.zeros_like(human.V0),
                                         V1=np.zeros_like(human.V1))
            self.step_faults.append("occlusion")
            return self._occluded
        if self._sched["measurement_missing"][k]:
            self.step_faults.append("measurement_missing")
            return None
        if self._sched["measurement_nan"][k]:
            self.step_faults.append("measurement_nan")
            P0 = human.P0.copy()
            bad = self._rng.random(len(P0)) < 0.5
            bad[self._rng.integers(len(P0))] = True
            P0[bad] = np.nan
            return replace(human, P0=P0)
        return human

    def _filter(self, t: float, measured):
        """The measurement the controller gets, or None to brake."""
        if _valid(measured):
            if self._last is not None:
                dt = t - self._last_t
                moved = np.maximum(row_norms(measured.P0 - self._last.P0),
                                   row_norms(measured.P1 - self._last.P1))
                allowed = measured.v_max * dt + 0.5 * measured.a_max * dt * dt + 0.01
                if (moved > allowed).any():
                    self.step_faults.append("human_jump")
                    log.warning("t=%.2f s: human measurement jumped %.2f m in %.2f s",
                                t, float(np.max(moved)), dt)
            self._last, self._last_t = measured, t
            return measured
        if self._last is None or t - self._last_t > self.spec.max_hold_s + 1e-9:
            self.step_faults.append("stale_brake")
            return None
        self.step_faults.append("held_measurement")
        return hold(self._last, t - self._last_t, self.horizon)

    # ------------------------------------------------------------------ the step
    def command(self, t: float, q, qd, target, human) -> Command:
        """One guarded step; never raises for anything the controller or sensors do."""
        self.step_faults = []
        self._k = max(0, int(round(t / self.Ts)))
        seen = self._filter(t, self._measure(t, human))
        if seen is None:
            return self.fallback(q, qd, target, {"status": "stale"})
        speed = np.maximum(row_norms(seen.V0), row_norms(seen.V1))
        ratio = float((speed / seen.v_max).max())
        self.max_speed_ratio = max(self.max_speed_ratio, ratio)
        if ratio > 1.0 + 1e-6:      # the controllers then enlarge their volumes (human_bounds)
            self.step_faults.append("human_too_fast")
        try:
            cmd = self.ctrl.command(t, q, qd, target, seen)
        except Exception as err:  # noqa: BLE001 - the loop must survive anything
            log.error("t=%.2f s: %s controller raised %s: %s; braking", t, self.name,
                      type(err).__name__, err)
            self.step_faults.append("controller_error")
            self.ctrl.reset()
            return self.fallback(q, qd, target, {"status": "controller_error",
                                                 "error": repr(err)})
        if not np.isfinite(cmd.u).all():
            self.step_faults.append("nonfinite_command")
            self.ctrl.reset()
            return self.fallback(q, qd, target, {**cmd.info, "status": "nonfinite_command"},
                                 cmd.solve_time_s)
        return cmd

    def fallback(self, q, qd, target, info: dict, solve_time_s: float = 0.0) -> Command:
        """The guard's safe command when the controller cannot be used this step: the
        controller's maximal braking stop, flagged as a fallback."""
        return Command(self.ctrl.brake(qd), "fallback", solve_time_s, True,
                       {**info, "fallback": "braking"})

    def brake(self, qd) -> np.ndarray:
        """The controller's braking acceleration, rad/s^2."""
        return self.ctrl.brake(qd)

    def reset(self) -> None:
        """Forget the previous steps (measurements, occlusion track, controller memory)."""
        self.ctrl.reset()
        self._last, self._last_t, self._occluded, self._k = None, 0.0, None, 0


def guard(ctrl, spec: FaultSpec | None, steps: int) -> FaultGuard:
    """``ctrl`` behind a :class:`FaultGuard` with the faults of ``spec`` over ``steps``."""
    return FaultGuard(ctrl, spec or FaultSpec(), steps)


def fault_counts(step_faults: list[list[str]]) -> dict[str, int]:
    """Steps per fault name, from the per-step records of a run."""
    out: dict[str, int] = {}
    for names in step_faults:
        for name in set(names):
            out[name] = out.get(name, 0) + 1
    return dict(sorted(out.items()))
