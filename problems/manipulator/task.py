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
        """Task over the robot's named configurations (default: place, then back to pick)."""
        missing = [n for n in ("pick", *sequence) if n not in robot.named_configurations]
        if missing:
            raise ModelError(f"robot {robot.name!r} has no named configuration(s) {missing}; "
                             "give them in its SRDF or pass goals explicitly")
        goals = [(n, np.asarray(robot.named_configurations[n], float)) for n in sequence]
        return cls(goals, tolerance, rest)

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
