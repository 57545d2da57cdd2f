"""The batched audit (one human-state call per step) against its one-instant-at-a-time
reference, on the states of a closed-loop run where the hand comes close."""

from __future__ import annotations

import numpy as np
import pytest

from problems.manipulator import ControllerConfig
from problems.manipulator.study import run
from problems.manipulator.study.audit import true_distance, true_distance_reference
from robots.errors import ScenarioError
from robots.human.warp import warp
from toolbox.geometry import pairwise_capsule_distance


def test_batched_human_state_is_the_state_of_each_instant(paper):
    times = np.array([0.0, 1.3, 2.25, 7.0])
    batch = paper.state(times)
    for i, t in enumerate(times):
        one = paper.state(float(t))
        got = batch.at(i)
        assert got.t == one.t
        for field in ("P0", "P1", "V0", "V1"):
            np.testing.assert_allclose(getattr(got, field), getattr(one, field), rtol=0,
                                       atol=1e-12)
    with pytest.raises(ScenarioError, match="several times"):
        paper.state(1.0).at(0)


@pytest.mark.parametrize("speed", [1.0, 1.5])
def test_batched_true_distance_equals_the_reference_on_a_run(yumi, paper, speed):
    """Every step of the first 4 s of the hybrid on the paper scenario (the hand reaches
    into the workspace from 1.5 s), the person also 1.5x faster (the warped scenario of
    the speed fault): the same distance to 1e-12 m."""
    metrics, log = run(yumi, paper, "hybrid", ControllerConfig(), t_max=4.0)
    human = warp(paper, speed=speed)
    Ts = metrics["Ts"]
    gaps, independent = [], []
    for k, t in enumerate(log.t):
        q, qd, u = np.asarray(log.q[k]), np.asarray(log.qd[k]), np.asarray(log.u[k])
        fast = true_distance(yumi, q, qd, u, human.state, t, Ts, human.state(t))
        ref = true_distance_reference(yumi, q, qd, u, human.state, t, Ts)
        gaps.append(abs(fast - ref))
        if k % 10 == 0:
            independent.append(abs(fast - _pinocchio_numpy_distance(yumi, q, qd, u, human,
                                                                    t, Ts)))
    assert max(gaps) < 1e-12
    assert max(independent) < 1e-9            # Pinocchio and numpy, no generated code
    assert min(log.distance) < 0.3            # the hand did come close


def _pinocchio_numpy_distance(robot, q0, qd0, u, human, t, Ts, substeps=5):
    """The audit's smallest distance from Pinocchio's kinematics and the numpy capsule
    distances, one instant at a time (shares no generated code with the audit)."""
    best = np.inf
    for i in range(substeps + 1):
        tau = Ts * i / substeps
        P0, P1, R = robot.capsule_endpoints(q0 + tau * qd0 + 0.5 * tau ** 2 * u)
        h = human.state(t + tau)
        best = min(best, float(pairwise_capsule_distance(P0, P1, R, h.P0, h.P1,
                                                         h.radii).distance.min()))
    return best


def test_the_compiled_audit_gives_the_bits_of_the_virtual_machine(yumi):
    """The audit's instants function runs compiled where gcc is found
    (``compiled_or_interpreted``, about 4 times faster) and must give CasADi's virtual
    machine's numbers bit for bit: the records of a sweep may not depend on whether the
    machine has a compiler.  Sabotage: compile it with ``-ffast-math`` instead of
    ``-ffp-contract=off`` (bits differ; seen)."""
    from problems.manipulator.study.audit import _InstantsAudit
    from toolbox.backends.native import compiler

    if compiler() is None:
        pytest.skip("no C compiler: the audit runs on the virtual machine")
    fast = _InstantsAudit(yumi, 9)
    interpreted = _interpreted_audit(yumi)
    assert fast._fun.class_name() == "External"          # the compiled library
    assert interpreted._fun.class_name() == "Map"
    rng = np.random.default_rng(5)
    Q = rng.uniform(yumi.q_lower, yumi.q_upper, size=(6, yumi.n))
    P0 = rng.normal(scale=0.5, size=(6, 9, 3))
    P1 = P0 + rng.normal(scale=0.2, size=(6, 9, 3))
    P1[:, 0] = P0[:, 0]                                  # a degenerate segment
    for k in range(40):
        got = fast(Q, P0 + 0.01 * k, P1 - 0.01 * k).copy()
        want = interpreted(Q, P0 + 0.01 * k, P1 - 0.01 * k)
        assert np.array_equal(got, want), k


def _interpreted_audit(robot):
    from unittest import mock

    from problems.manipulator.study import audit

    with mock.patch.object(audit, "compiled_or_interpreted", lambda fn: fn):
        return audit._InstantsAudit(robot, 9)


def test_without_a_compiler_the_audit_runs_interpreted(yumi, monkeypatch, caplog):
    """No gcc: the audit keeps CasADi's virtual machine (the same numbers, test above)
    and says so once in the log, instead of failing the run."""
    import logging

    from problems.manipulator.study.audit import _InstantsAudit
    from toolbox.backends import native
    from toolbox.reductions import compiled

    monkeypatch.setattr(native, "compiler", lambda: None)
    monkeypatch.setattr(compiled, "_SAID", set())
    with caplog.at_level(logging.INFO, logger="toolbox.reductions.compiled"):
        audit = _InstantsAudit(yumi, 9)
    assert audit._fun.class_name() == "Map"
    assert "no C compiler" in caplog.text


def test_the_human_given_for_the_first_instant_is_the_one_audited_there(yumi, paper):
    """``human0`` (the person the caller already has at t) replaces the batch's first
    instant: with a person moved 0.3 m towards the robot at t only, the batched audit
    equals the reference that sees that person at t and the scenario afterwards, and is
    below the audit without it.  Sabotage: ``human0`` ignored, fails (seen)."""
    from dataclasses import replace

    t, Ts = 2.0, 0.05
    q = 0.5 * (yumi.q_lower + yumi.q_upper)
    qd, u = np.zeros(yumi.n), np.zeros(yumi.n)
    here = paper.state(t)
    centre = here.P0.mean(axis=0)
    shift = -0.3 * centre / np.linalg.norm(centre)          # towards the robot's base
    moved = replace(here, P0=here.P0 + shift, P1=here.P1 + shift)

    def seen(tt):
        return moved if np.ndim(tt) == 0 and tt == t else paper.state(tt)

    got = true_distance(yumi, q, qd, u, paper.state, t, Ts, moved)
    ref = true_distance_reference(yumi, q, qd, u, seen, t, Ts)
    assert abs(got - ref) < 1e-12
    assert got < true_distance(yumi, q, qd, u, paper.state, t, Ts) - 1e-3
