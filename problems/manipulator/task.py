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


#: named configurations a robot file may use as the start of a derived task
HOME_NAMES = ("home", "default", "ready", "neutral")
#: end-effector positions of the derived pick and place, m, in the robot base frame: the
#: YuMi task's (robots/yumi_left), so that every robot works where the scenarios' people
#: reach
PICK_XYZ = np.array([0.40, 0.25, 0.15])
PLACE_XYZ = np.array([0.40, 0.00, 0.15])


def task_configurations(robot) -> dict[str, np.ndarray]:
    """``{"pick": q, "place": q}`` for ``robot`` (rad).

    The robot's own ``pick`` and ``place`` (SRDF group states) when it has them; otherwise
    the configurations that put the end effector at ``PICK_XYZ`` and ``PLACE_XYZ``,
    found by damped least squares from the robot's home configuration (the first of
    ``HOME_NAMES`` it names, else the middle of its joint ranges), place first and pick
    from place so that the two are on the same branch.

    Raises
    ------
    ModelError
        When the robot cannot reach those positions (give pick and place in its SRDF).
    """
    named = robot.named_configurations
    if "pick" in named and "place" in named:
        return {"pick": np.asarray(named["pick"], float),
                "place": np.asarray(named["place"], float)}
    home = next((np.asarray(named[n], float) for n in HOME_NAMES if n in named), None)
    if home is None:
        lo, hi = robot.q_lower, robot.q_upper
        home = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    place = _reach(robot, home, PLACE_XYZ)
    pick = _reach(robot, place, PICK_XYZ)
    return {"pick": pick, "place": place}


def _reach(robot, q0: np.ndarray, xyz: np.ndarray, iters: int = 300) -> np.ndarray:
    """Joint values (rad) that put the end effector at ``xyz`` (m), within the limits."""
    margin = 0.05
    lo, hi = robot.q_lower + margin, robot.q_upper - margin
    q = np.clip(np.asarray(q0, float), lo, hi)
    for _ in range(iters):
        snap = robot.snapshot(q)
        err = xyz - snap.ee_position
        if np.linalg.norm(err) < 1e-5:
            return q
        J = snap.ee_jacobian
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err)
        step = np.max(np.abs(dq))
        q = np.clip(q + (dq * 0.2 / step if step > 0.2 else dq), lo, hi)
    raise ModelError(f"robot {robot.name!r} cannot reach {xyz.tolist()} m from its home "
                     "configuration for the derived pick and place; give 'pick' and "
                     "'place' group states in its SRDF")
