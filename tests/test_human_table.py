"""The tabulated person (robots.human.table) against the scenario's own ``state``.

The scenario's ``state`` (pose from the keyframe tracks, complex-step forward kinematics
of the capsule chain, base frame) is the reference.  The table must give the same
capsules and velocities (to 1e-12 m and m/s; in practice bit for bit) on the scripted
scenarios, on random operators and on warped ones, at the instants a run asks for (one
and six at a time) and at others (which it hands to the scenario); and a closed loop
must give the same records with and without it.
"""

from __future__ import annotations

import importlib
import json
import logging

import numpy as np
import pytest

from problems.manipulator.study.records import deterministic_bytes
from problems.manipulator.study.run import run_instants
from robots.human import load_scenario, random_scenario, scenario_names
from robots.human.table import tabulate
from robots.human.warp import warp
from toolbox.errors import HybridError

run_module = importlib.import_module("problems.manipulator.study.run")  # not run()

TS = 0.05
STEPS = 120
FIELDS = ("P0", "P1", "V0", "V1")
TOL = 1e-12


def _scenarios():
    for name in scenario_names():
        yield name, load_scenario(name)
    for seed in (1, 7, 23):                     # random operators
        yield f"random-{seed}", random_scenario(seed, duration=12.0)
    yield "paper-warped", warp(load_scenario("paper"), start=1.5, speed=1.4)


def _largest_difference(a, b) -> float:
    assert np.shape(a.t) == np.shape(b.t) and np.array_equal(a.t, b.t)
    assert a.names == b.names and np.array_equal(a.radii, b.radii)
    return max(float(np.max(np.abs(getattr(a, f) - getattr(b, f)))) for f in FIELDS)


@pytest.mark.parametrize("name, scenario", list(_scenarios()), ids=lambda v: str(v)[:20])
def test_table_equals_the_scenario(name, scenario):
    table = tabulate(scenario, run_instants(STEPS, TS))
    taus = TS * np.arange(6) / 5
    worst, bitwise = 0.0, True
    for k in range(STEPS):
        t = k * TS
        for got, ref in ((table.state(t), scenario.state(t)),
                         (table.state(t + taus), scenario.state(t + taus))):
            diff = _largest_difference(got, ref)
            worst, bitwise = max(worst, diff), bitwise and diff == 0.0
    assert table.misses == 0 and table.hits == 2 * STEPS
    assert worst <= TOL, (name, worst)
    assert bitwise, (name, worst)          # the same operations per instant


def test_times_outside_the_table_are_asked_of_the_scenario():
    scenario = random_scenario(5, duration=12.0)
    table = tabulate(scenario, run_instants(20, TS))
    rng = np.random.default_rng(0)
    for t in rng.uniform(0.0, 5.0, 10):                       # not on the grid
        assert _largest_difference(table.state(t), scenario.state(t)) == 0.0
    mixed = np.array([0.0, 0.0123, 0.05])                     # one instant off the grid
    assert _largest_difference(table.state(mixed), scenario.state(mixed)) == 0.0
    assert table.misses == 11 and table.hits == 0
    assert table.name == scenario.name and table.bounds is scenario.bounds


def test_a_looked_up_state_is_a_fresh_array():
    table = tabulate(load_scenario("paper"), [0.0, 0.05])
    s = table.state(0.05)
    s.P0[:] = 0.0                                             # the caller's own copy
    assert np.any(table.state(0.05).P0 != 0.0)


def test_only_a_scripted_motion_is_tabulated():
    """A scenario object that is not a script (here a tracker that fails at 1 s) is
    refused by the table, and run() asks it at every step instead: the failure comes
    at the step it belongs to (tests/test_run_output.py checks the kept steps)."""
    from robots.human.table import scripted

    paper = load_scenario("paper")

    class Tracker:
        name = "tracker"

        def state(self, t):
            return paper.state(t)

    assert scripted(paper) and scripted(warp(paper, start=1.0, speed=1.2))
    assert not scripted(Tracker())
    with pytest.raises(HybridError, match="only a scripted motion"):
        tabulate(Tracker(), [0.0])


def test_no_time_is_refused():
    with pytest.raises(HybridError, match="at least one finite time"):
        tabulate(load_scenario("paper"), [])


SETTINGS = {"seed": 0, "duration": 12.0, "episode": "reach", "faults": {}, "Ts": 0.05,
            "robots": ["yumi_left"], "cfg": {}, "t_max": 2.5}


def test_closed_loop_records_are_unchanged(monkeypatch):
    """sweep_task's records (hybrid and nominal, three random runs) with the table and
    with the scenario asked at every step: the same bytes apart from the timing fields;
    every instant of the runs was found in the table."""
    from problems.manipulator.study.sweep import sweep_task

    tables = []

    def spy(scenario, times):
        tables.append(tabulate(scenario, times))
        return tables[-1]

    records = {}
    # sweep_task quiets these loggers while it runs (a worker's log), and gives them back
    # their levels: the tests that read the run log after this one depend on it
    levels = {name: logging.getLogger(name).level for name in ("problems", "toolbox")}
    for use in (False, True):
        monkeypatch.setattr(run_module, "HUMAN_TABLE", use)
        monkeypatch.setattr(run_module, "tabulate", spy)
        records[use] = [deterministic_bytes(json.dumps(rec)) for i in range(3)
                        for rec in sweep_task(SETTINGS, i, ["hybrid", "nominal"])]
    assert {name: logging.getLogger(name).level for name in levels} == levels
    assert len(tables) == 6
    assert all(t.misses == 0 and t.hits > 0 for t in tables)
    assert records[True] == records[False]
