"""What every compared controller shares: the command of one control step, the controller
interface (robot, settings, the task's trajectory generator, the braking stop), and the
human's swept volumes as every controller builds them.

Every controller maps (t, q, qd, target, human state) to a joint acceleration held over
the next sample interval, with the mode it used.  None of them sees the human's future.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from toolbox.geometry import fast_swept_capsules, row_norms

from .config import ControllerConfig
from .trajectory import TrajectoryGenerator, braking

log = logging.getLogger(__name__)


#: What a fallback step applied, ``Command.info["fallback"]`` (counted per run in
#: metrics.json's ``fallback_kinds``): the recovery MIQP's answer (its slacked safety
#: rows), a time-limited MIQP's incumbent (it satisfies every row), the one-step evasive
#: correction, or a braking stop.
FALLBACK_KINDS = ("recovery", "incumbent", "evasive", "braking")


def fallback_kind(cmd) -> str:
    """The kind of fallback a fallback step applied (``"unlabelled"`` for a controller
    of one's own that does not say), ``""`` for a step that is none."""
    if not cmd.fallback:
        return ""
    return cmd.info.get("fallback", "unlabelled") if cmd.info else "unlabelled"


@dataclass
class Command:
    """One control step's output.

    u : joint acceleration over [t, t + Ts), rad/s^2; mode : name of the active mode;
    solve_time_s : time in the optimiser, s; fallback : True when the safe fallback was
    applied; info : extras (status, distances, q_ev ...).
    """

    u: np.ndarray
    mode: str
    solve_time_s: float = 0.0
    fallback: bool = False
    info: dict = field(default_factory=dict)


def human_bounds(human) -> tuple[np.ndarray, bool]:
    """Speed bounds to assume (m/s): the declared ones, raised to the measured speed when
    the human moves faster than assumed (the event is logged and reported)."""
    speed = np.maximum(row_norms(human.V0), row_norms(human.V1))
    if (speed <= human.v_max * (1 + 1e-9) + 1e-9).all():
        return human.v_max, False
    log.warning("human faster than the assumed bound (%.2f m/s); swept volumes enlarged",
                float(speed.max()))
    return np.maximum(human.v_max, speed * 1.05), True


def swept_volumes(human, horizon: float, allow_shift: bool = True):
    """Swept capsules of the human over ``horizon`` s (see :func:`human_bounds`), through
    the generated function of :mod:`toolbox.geometry.compiled_swept` (the bits of
    :func:`toolbox.geometry.swept_capsules`)."""
    v_max, too_fast = human_bounds(human)
    return fast_swept_capsules(human.P0, human.P1, human.V0, human.V1, human.radii, horizon,
                               v_max, human.a_max, allow_shift=allow_shift), too_fast


class Controller:
    """Common part: robot, limits, trajectory generator of the task.

    The nominal motion has the task's limits (``ControllerConfig.task_limits``); the
    braking stop the robot's full deceleration, for every controller.
    """

    name = "controller"
    modes: tuple[str, ...] = ()

    def __init__(self, robot, cfg: ControllerConfig | None = None) -> None:
        self.robot = robot
        self.cfg = cfg or ControllerConfig()
        v_task, a_task = self.cfg.task_limits(robot)
        self.tga = TrajectoryGenerator(v_task, a_task, self.cfg.j_max, a_brake=robot.a_max)

    def reset(self) -> None:
        """Forget the previous step."""

    def command_replaced(self, u: np.ndarray) -> None:
        """Told that this step's command was not applied and ``u`` (rad/s^2) was instead
        (a shield's braking).  A controller with memory of its own plan forgets or
        re-seeds it; the default has none and does nothing."""

    def nominal(self, q, qd, target) -> np.ndarray:
        """Nominal accelerations (N, n) towards ``target``."""
        return self.tga.accelerations(q, qd, target, self.cfg.Ts, self.cfg.N)

    def brake(self, qd) -> np.ndarray:
        """Maximal braking acceleration, rad/s^2."""
        return braking(qd, self.robot.a_max, self.cfg.Ts)

    def command(self, t: float, q, qd, target, human) -> Command:  # pragma: no cover
        raise NotImplementedError
