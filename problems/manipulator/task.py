"""The pick and place task: from pick to place and back (the paper's parts 1 and 2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from toolbox.errors import ModelError


@dataclass
class PickAndPlace:
    """Goals visited in turn; a goal is reached when every joint is within ``tolerance``
    (rad) of it and every joint speed below ``rest`` (rad/s).

    Attributes
    ----------
    goals : list of (name, q) pairs, visited in order.
    reached_at : time (s) at which each goal was reached.
    """

    goals: list[tuple[str, np.ndarray]]
    tolerance: float = 0.01
    rest: float = 0.02
    index: int = 0
    reached_at: list[float] = field(default_factory=list)

    @classmethod
    def from_robot(cls, robot, tolerance: float = 0.01, rest: float = 0.02,
                   sequence: tuple[str, ...] = ("place", "pick")) -> PickAndPlace:
        """Task over the robot's pick and place configurations (see
        :func:`task_configurations`): place, then back to pick."""
        confs = task_configurations(robot)
        missing = [n for n in sequence if n not in confs]
        if missing:
            raise ModelError(f"robot {robot.name!r} has no configuration(s) {missing} for the "
                             "task; name them in its SRDF (group_state)")
        return cls([(n, confs[n]) for n in sequence], tolerance, rest)

    @property
    def done(self) -> bool:
        """All goals reached."""
        return self.index >= len(self.goals)

    @property
    def target(self) -> np.ndarray:
        """Current goal configuration (the last one once done)."""
        return self.goals[min(self.index, len(self.goals) - 1)][1]

    @property
    def phase(self) -> str:
        """Name of the current goal."""
        return self.goals[min(self.index, len(self.goals) - 1)][0]

    def update(self, t: float, q, qd) -> bool:
        """Advance when the current goal is reached; returns True when all are done."""
        if not self.done and np.max(np.abs(np.asarray(q) - self.target)) <= self.tolerance \
                and np.max(np.abs(qd)) <= self.rest:
            self.reached_at.append(float(t))
            self.index += 1
        return self.done


#: named configurations a robot file may use as the centre of a derived task
HOME_NAMES = ("home", "default", "ready", "neutral")
#: base-joint swing between the derived pick and place, rad
DERIVED_SWING = 0.3


def task_configurations(robot) -> dict[str, np.ndarray]:
    """``{"pick": q, "place": q}`` for ``robot`` (rad).

    The robot's own ``pick`` and ``place`` (SRDF group states) when it has them; otherwise
    a pick and place derived from its home configuration (the first of ``HOME_NAMES`` it
    names, else the middle of its joint ranges, else zeros): the first actuated joint
    (usually the base rotation) swung by +-0.3 rad, clipped to the limits.
    """
    named = robot.named_configurations
    if "pick" in named and "place" in named:
        return {"pick": np.asarray(named["pick"], float),
                "place": np.asarray(named["place"], float)}
    home = next((np.asarray(named[n], float) for n in HOME_NAMES if n in named), None)
    if home is None:
        lo, hi = robot.q_lower, robot.q_upper
        home = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    margin = 0.05
    out = {}
    for name, sign in (("pick", 1.0), ("place", -1.0)):
        q = home.copy()
        q[0] += sign * DERIVED_SWING
        out[name] = np.clip(q, robot.q_lower + margin, robot.q_upper - margin)
    return out
