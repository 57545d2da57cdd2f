"""The shield around any controller: apply a command only if the robot can still brake to
rest from where it leads, clear of the person's reachable occupancy; else keep braking.

Why the robot then never touches the person while it moves (the induction of
docs/safety.md, "The verified shield"): at every step the current state has a braking
trajectory that was verified clear, against an occupancy that contains the true person
at every later time while the bounds hold.  At the start the robot is at rest (its
braking trajectory is to stay).  If the candidate is verified, the new state's braking
trajectory is the one just verified.  If not, the braking law is applied: the robot
follows the braking trajectory verified earlier, and the new state's braking trajectory
is its remainder (the law is a state feedback).  A braking command from any other source
(the fault guard's stops) is the same law, so it keeps the invariant too.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..command import Command
from .braking import brake_law
from .verify import BrakingVerifier

__all__ = ["Shield", "shielded", "shield_metrics", "SHIELD_MODE"]

log = logging.getLogger(__name__)

#: the mode logged on a step where the shield replaced the controller's command
SHIELD_MODE = "shield"


class Shield:
    """A controller whose every command is verified by a :class:`BrakingVerifier`.

    Same interface as the controllers (``name``, ``modes``, ``command``, ``reset``,
    ``brake``, ``cfg``; other attributes are the wrapped controller's).

    When a command is refused, the wrapped controller's ``command_replaced(u)`` is called,
    if it has one, with the braking acceleration applied instead (rad/s^2), so that a
    controller with memory of its own plan (the hybrid's switching reference and warm
    start) does not believe the refused command was applied.  A controller without the
    method is shielded all the same.

    Parameters
    ----------
    ctrl : Controller
        Any controller: ``command(t, q, qd, target, human) -> Command``.
    verifier : BrakingVerifier
        The check of one command.

    Attributes
    ----------
    interventions : int
        Steps whose command was replaced by braking.
    check_ms : list of float
        Wall time of every check, ms.
    """

    def __init__(self, ctrl, verifier: BrakingVerifier) -> None:
        self.ctrl, self.verifier = ctrl, verifier
        self.name = ctrl.name
        self.modes = tuple(ctrl.modes) + (SHIELD_MODE,)
        self.interventions = 0
        self.check_ms: list[float] = []

    def __getattr__(self, name):
        # only called for attributes the shield lacks: the wrapped controller's
        if name == "ctrl":
            raise AttributeError(name)
        return getattr(self.ctrl, name)

    def reset(self) -> None:
        self.ctrl.reset()

    def brake(self, qd) -> np.ndarray:
        """The braking law the verification assumes, rad/s^2."""
        return brake_law(qd, self.ctrl.robot.a_max, self.verifier.Ts)

    def command(self, t, q, qd, target, human) -> Command:
        cmd = self.ctrl.command(t, q, qd, target, human)
        robot = self.ctrl.robot
        u = np.clip(np.asarray(cmd.u, dtype=float), -robot.a_max, robot.a_max)
        t0 = time.perf_counter()
        verdict = self.verifier.verify(q, qd, u, human) if np.all(np.isfinite(u)) else None
        self.check_ms.append((time.perf_counter() - t0) * 1e3)
        info = dict(cmd.info)
        if verdict is not None and verdict.ok:
            info["shield_clearance_m"] = verdict.clearance
            return Command(u, cmd.mode, cmd.solve_time_s, cmd.fallback, info)
        self.interventions += 1
        if verdict is None:
            why = "non-finite command"
        else:
            why = (f"clearance {verdict.clearance:.3f} m < margin {self.verifier.margin:.3f} m "
                   f"(robot capsule {verdict.robot_capsule}, {verdict.body_part}, at "
                   f"+{verdict.at:.2f} s of a {verdict.stop_time:.2f} s stop)")
            info["shield_clearance_m"] = verdict.clearance
        log.warning("t=%.2f s: shield intervention: %s command of mode %s refused, %s; "
                    "braking", t, self.name, cmd.mode, why)
        info["shield"] = "brake"
        info["shield_refused_mode"] = cmd.mode
        u_brake = self.brake(qd)
        tell = getattr(self.ctrl, "command_replaced", None)
        if callable(tell):
            tell(u_brake)
        return Command(u_brake, SHIELD_MODE, cmd.solve_time_s, False, info)


def shielded(ctrl, cfg) -> Shield:
    """``ctrl`` behind a shield with the settings of ``cfg`` (a ControllerConfig:
    ``shield_margin``, ``shield_reaction``, ``shield_substeps``, ``Ts``)."""
    verifier = BrakingVerifier(ctrl.robot, cfg.Ts, cfg.shield_margin, cfg.shield_reaction,
                               cfg.shield_substeps)
    return Shield(ctrl, verifier)


def _find_shield(ctrl):
    seen = 0
    while ctrl is not None and seen < 10:
        if isinstance(ctrl, Shield):
            return ctrl
        ctrl = ctrl.__dict__.get("ctrl")
        seen += 1
    return None


def shield_metrics(ctrl) -> dict:
    """The shield's figures of a run (keys of metrics.json): whether it was on, its
    interventions, and the check's wall time (median, p99, max, ms)."""
    shield = _find_shield(ctrl)
    if shield is None:
        return {"shield": False, "shield_interventions": None, "shield_check_ms": None}
    ms = np.asarray(shield.check_ms, float)
    stats = ({k: float(np.percentile(ms, p)) for k, p in (("median", 50), ("p99", 99),
                                                         ("max", 100))} if ms.size else None)
    return {"shield": True, "shield_interventions": int(shield.interventions),
            "shield_check_ms": stats}
