"""Seeded random human motions in the scenario format, within given bounds.

A random operator alternates between standing somewhere in the room and visiting the table:
walk up, lean over it, reach one to three times into the robot's workspace with either hand
(each reach: move, hold, retract), straighten up, walk away.  The result is an ordinary
scenario description (a dict that :func:`robots.human.scenario_from_dict` validates, and that
can be saved as JSON), so random motions obey exactly the rules of hand-written ones.

If the validated script would exceed the speed or acceleration bounds, every duration is
stretched by 25 % and the same seed is drawn again (the slower motion may hold fewer visits
in the same duration); a seed therefore always gives the same motion for the same bounds.
The script finishes its last visit after ``duration``; it is checked over ``[0, duration]``
only (``Scenario.checked_until_s``), and a run may not last longer (the sweep asks for a
duration of at least its runs').
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ScenarioError
from .model import REST_ARM, HumanModel
from .scenario import FORMAT, Scenario, build_scenario

__all__ = ["random_scenario", "random_scenario_spec"]

Box = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]

# The YuMi-left working area relative to its base (m), as the task uses it.
WORKSPACE: Box = ((0.2, 0.6), (-0.1, 0.4), (0.0, 0.4))
DEFAULT_BOUNDS = {"v_max_body": 1.6, "v_max_arms": 2.0, "a_max": 5.0}
_MAX_STRETCHES = 10


def _heading_to(a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    return float(np.arctan2(d[1], d[0]))


class _Script:
    """Keyframes being written, with the clock and the pelvis pose at the end of the script."""

    def __init__(self, xy: np.ndarray, heading: float, t0: float, stretch: float) -> None:
        self.t = t0
        self.stretch = stretch
        self.xy = xy
        self.heading = heading
        self.pelvis = [self._frame()]
        self.torso: list[dict] = []
        self.arms: dict[str, list[dict]] = {"left": [], "right": []}

    def _frame(self) -> dict[str, Any]:
        return {"time": round(self.t, 4), "xy": [round(float(v), 4) for v in self.xy],
                "heading": round(self.heading, 4)}

    def wait(self, seconds: float) -> None:
        self.t += seconds * self.stretch

    def move(self, seconds: float, xy: np.ndarray | None = None,
             heading: float | None = None) -> None:
        self.wait(seconds)
        self.xy = self.xy if xy is None else xy
        self.heading = self.heading if heading is None else heading
        self.pelvis.append(self._frame())


def _visit(rng: np.random.Generator, sc: _Script, model: HumanModel, workspace: Box) -> None:
    """Walk to the table, lean, reach one to three times, straighten up."""
    near = np.array([rng.uniform(0.88, 1.0), rng.uniform(-0.1, 0.4)])
    facing = float(np.pi + rng.uniform(-0.2, 0.2))
    walk = _heading_to(sc.xy, near)
    sc.move(rng.uniform(1.0, 1.8), heading=walk)  # turn on the spot towards the table
    sc.move(np.linalg.norm(near - sc.xy) / rng.uniform(0.6, 1.0), xy=near, heading=facing)
    pitch = float(rng.uniform(0.1, 0.4))
    sc.torso.append({"time": round(sc.t, 4), "pitch": 0.0})
    sc.wait(1.0)
    sc.torso.append({"time": round(sc.t, 4), "pitch": round(pitch, 4)})
    body = np.concatenate([[*near, facing, pitch], REST_ARM, REST_ARM])
    lo = np.array([r[0] for r in workspace]) + 0.05
    hi = np.array([r[1] for r in workspace]) - 0.05
    for _ in range(int(rng.integers(1, 4))):
        side = "right" if rng.random() < 0.5 else "left"
        target = None
        for _try in range(30):
            # checked as written into the script (rounded to 0.1 mm): a candidate at the
            # edge of the range of motion can leave it by the rounding alone
            cand = [round(float(v), 4) for v in rng.uniform(lo, hi)]
            try:
                model.arm_angles_for_target(body, side, np.array(cand))
            except ScenarioError:
                continue
            target = cand
            break
        if target is None:
            continue
        frames = sc.arms[side]
        move, hold = rng.uniform(1.0, 1.6), rng.uniform(0.3, 1.0)
        frames.append({"time": round(sc.t, 4), "rest": True})
        sc.wait(move)
        frames.append({"time": round(sc.t, 4), "target": target})
        sc.wait(hold)
        frames.append({"time": round(sc.t, 4), "target": target})
        sc.wait(move)
        frames.append({"time": round(sc.t, 4), "rest": True})
        sc.wait(rng.uniform(0.2, 1.0))
    sc.torso.append({"time": round(sc.t, 4), "pitch": round(pitch, 4)})
    sc.wait(1.0)
    sc.torso.append({"time": round(sc.t, 4), "pitch": 0.0})
    sc.move(0.0)


def _far_point(rng: np.random.Generator) -> np.ndarray:
    # Somewhere in the room in front of the table, out of the robot's reach.
    while True:
        r, a = rng.uniform(1.8, 2.8), rng.uniform(-1.3, 1.3)
        p = np.array([r * np.cos(a), r * np.sin(a)])
        if p[0] >= 1.0:
            return p


def random_scenario_spec(
    seed: int,
    *,
    duration: float = 30.0,
    bounds: dict[str, float] | None = None,
    floor_height: float = -0.9,
    workspace: Box = WORKSPACE,
    stretch: float = 1.0,
) -> dict[str, Any]:
    """The scenario description (a JSON-ready dict) of a seeded random motion.

    Parameters
    ----------
    seed : int
        Seed of the random generator; same seed, same motion.
    duration : float, optional
        Length of the scenario (s).
    bounds : dict, optional
        ``v_max_body``, ``v_max_arms`` (m/s) and ``a_max`` (m/s^2); default 1.6, 2.0, 5.0.
    floor_height : float, optional
        Floor height below the robot base (m), default -0.9.
    workspace : tuple of three (min, max) pairs, optional
        Box (m, robot base frame) where the hand targets are drawn.
    stretch : float, optional
        Factor on every duration (slower motion for larger values).
    """
    rng = np.random.default_rng(seed)
    model = HumanModel(floor_height=floor_height)
    start = _far_point(rng)
    sc = _Script(start, _heading_to(start, np.zeros(2)), -rng.uniform(0.0, 4.0), stretch)
    while sc.t < duration:
        _visit(rng, sc, model, workspace)
        away = _far_point(rng)
        sc.move(rng.uniform(0.8, 1.5), heading=_heading_to(sc.xy, away))
        sc.move(np.linalg.norm(away - sc.xy) / rng.uniform(0.7, 1.2), xy=away)
        sc.wait(rng.uniform(0.5, 4.0))
        sc.move(0.0)
    spec: dict[str, Any] = {
        "format": FORMAT,
        "name": f"random_{seed}",
        "description": f"Random visits to the table (seed {seed}).",
        "duration": float(duration),
        "floor_height": float(floor_height),
        "bounds": dict(bounds or DEFAULT_BOUNDS),
        "pelvis": sc.pelvis,
        "torso": sc.torso,
        "arms": {side: frames for side, frames in sc.arms.items() if frames},
    }
    return spec


def random_scenario(
    seed: int,
    *,
    duration: float = 30.0,
    bounds: dict[str, float] | None = None,
    floor_height: float = -0.9,
    workspace: Box = WORKSPACE,
) -> Scenario:
    """A validated random scenario; see :func:`random_scenario_spec` for the parameters.

    Raises
    ------
    ScenarioError
        If no stretch of the timings up to 10 x 25 % fits the bounds (bounds far too tight).
    """
    stretch = 1.0
    for _ in range(_MAX_STRETCHES):
        spec = random_scenario_spec(seed, duration=duration, bounds=bounds,
                                    floor_height=floor_height, workspace=workspace,
                                    stretch=stretch)
        try:
            return build_scenario(spec, check_until=duration, first_violation=True)
        except ScenarioError as err:
            if "above the bound" not in str(err):
                raise
            stretch *= 1.25
    raise ScenarioError(f"random scenario {seed}: no timing within {_MAX_STRETCHES} stretches "
                        f"fits the bounds {bounds}; loosen them")
