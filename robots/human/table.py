"""A scripted person evaluated once for all the instants a closed loop will ask for.

The human motion is scripted: it does not depend on the robot, so every instant a run
needs (the control instants and the audit's sub-steps) is known before it starts.
:func:`tabulate` evaluates the scenario at all of them in a few batched calls of its own
``state`` (numpy over a leading time axis: one batched call costs about as much as one
single-instant call, so a 30 s run's 4200 instants take about 10 ms instead of about 2 s)
and answers ``state(t)`` from the table: a time that is in it (the same float) is
looked up, any other time is evaluated by the scenario itself.  The scenario's own
``state`` stays the reference (tests/test_human_table.py compares the two, and the
closed-loop records with and without the table).  The batched evaluation performs the
same floating-point operations per instant as the single one, so on the platforms
tested the looked-up states are bit for bit the scenario's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ScenarioError
from .scenario import HumanState

__all__ = ["TabulatedScenario", "scripted", "tabulate"]

#: Instants per batched call while the table is built (bounds the temporaries).
CHUNK = 2048


class TabulatedScenario:
    """``scenario`` with its states at ``times`` computed in advance.

    It answers :meth:`state` like the scenario (and carries its other attributes:
    ``name``, ``bounds``, ``model``, ``duration`` ...), from the table for a time that is
    in it, from the scenario otherwise.

    Parameters
    ----------
    scenario : Scenario or WarpedScenario
        A scripted motion (:func:`scripted`), with ``state(t)`` for an array of times
        ``t`` (s).
    times : array_like
        The instants to tabulate (s, the scenario's clock); duplicates are fine.
    """

    def __init__(self, scenario: Any, times: ArrayLike) -> None:
        if not scripted(scenario):
            raise ScenarioError(f"only a scripted motion (Scenario, WarpedScenario) can be "
                                f"tabulated, not {type(scenario).__name__}: ask its state "
                                "at each time instead")
        flat = np.unique(np.asarray(times, dtype=float).reshape(-1))
        if flat.size == 0 or not np.all(np.isfinite(flat)):
            raise ScenarioError("tabulate needs at least one finite time (s)")
        self.scenario = scenario
        parts = [scenario.state(flat[i:i + CHUNK]) for i in range(0, flat.size, CHUNK)]
        first = parts[0]
        self.times = flat
        self._index = {float(t): i for i, t in enumerate(flat)}
        self._fields = {name: _frozen(np.concatenate([getattr(p, name) for p in parts]))
                        for name in ("P0", "P1", "V0", "V1")}
        self._constant = (first.radii, first.names, first.v_max, first.a_max)
        self.hits = 0
        self.misses = 0

    def __getattr__(self, name: str) -> Any:
        if name == "scenario":                 # not yet set (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.scenario, name)

    def state(self, t: float | ArrayLike) -> HumanState:
        """The person at time ``t`` (s) (or at each time of an array), robot base frame:
        the scenario's ``state(t)``, looked up when every time is in the table."""
        if type(t) is float or np.ndim(t) == 0:
            i = self._index.get(float(t))
            if i is None:
                self.misses += 1
                return self.scenario.state(t)
            self.hits += 1
            f = self._fields                   # fresh arrays, as the scenario's
            return HumanState(float(t), f["P0"][i].copy(), f["P1"][i].copy(),
                              f["V0"][i].copy(), f["V1"][i].copy(), *self._constant)
        ts = np.asarray(t, dtype=float)
        get = self._index.get
        idx = [get(v) for v in ts.reshape(-1).tolist()]
        if None in idx:
            self.misses += 1
            return self.scenario.state(t)
        self.hits += 1
        f = self._fields
        first = idx[0] if idx else 0
        if ts.ndim == 1 and idx == list(range(first, first + len(idx))):
            # consecutive entries (the audit's sub-steps, as a rule): copies of a slice,
            # the same arrays as the gather below
            sel = slice(first, first + len(idx))
            return HumanState(ts.copy(), f["P0"][sel].copy(), f["P1"][sel].copy(),
                              f["V0"][sel].copy(), f["V1"][sel].copy(), *self._constant)
        sel = np.asarray(idx, dtype=int).reshape(ts.shape)
        return HumanState(ts.copy(), f["P0"][sel], f["P1"][sel], f["V0"][sel],
                          f["V1"][sel], *self._constant)

    def __repr__(self) -> str:
        return f"TabulatedScenario({self.scenario!r}, {self.times.size} instants)"


def scripted(scenario: Any) -> bool:
    """Whether ``scenario`` is a scripted motion, known in advance: a
    :class:`~robots.human.Scenario`, or a :class:`~robots.human.warp.WarpedScenario` of
    one.  Anything else with a ``state`` (a live tracker, a wrapper that may fail or
    change at some time) must be asked at the time itself, not tabulated."""
    from .scenario import Scenario
    from .warp import WarpedScenario

    if isinstance(scenario, WarpedScenario):
        return scripted(scenario.base)
    return isinstance(scenario, Scenario)


def _frozen(arr: NDArray) -> NDArray:
    """``arr`` made read-only (the table is never written after it is built)."""
    arr.flags.writeable = False
    return arr


def tabulate(scenario: Any, times: ArrayLike) -> TabulatedScenario:
    """:class:`TabulatedScenario` of ``scenario`` at ``times`` (s)."""
    return TabulatedScenario(scenario, times)
