"""Fault injection: the loop never raises, the fallback is logged, no avoidable contact.

Every closed-loop test runs on a reach episode where the nominal trajectory, which
ignores the person, does hit them (checked in the test itself: on a harmless scenario a
"no contact" assertion could not fail).  ``tests/test_sabotage.py`` breaks the safety net
in four ways and checks that this file then fails.
"""

from dataclasses import replace

import numpy as np
import pytest

from problems.manipulator import ControllerConfig
from problems.manipulator.controllers import NominalController
from problems.manipulator.study import run
from problems.manipulator.study.audit import REST_SPEED_MPS
from problems.manipulator.study.faults import FaultGuard, FaultSpec, hold
from problems.manipulator.study.sweep import scenario_for_run
from problems.manipulator.trajectory import braking
from robots.errors import ScenarioError
from robots.human.warp import warp
from toolbox.errors import ModelError
from toolbox.geometry import reach_bound

T_MAX = 3.0     # a reach episode: 0.5 s of approach, the reach, the hold, the retreat
#: the test sweeps' reach episodes (tests/test_sweep.py), here 3 s long
EPISODES = {"seed": 0, "duration": 12.0, "episode": "reach", "faults": {}, "t_max": T_MAX}
#: run 12: the right hand reaches into the arm's path (nominal: 33 contact steps from
#: 1.35 s); run 20: the hand reaches close to the arm (nominal: 15 contact steps)
HIT, CLOSE = 12, 20


def _steps_with(log, name):
    return [k for k, f in enumerate(log.faults) if name in f]


@pytest.fixture(scope="module")
def episodes(yumi):
    """Scenario and the nominal trajectory's metrics of each episode, built once."""
    out = {}
    for i in (HIT, CLOSE):
        sc = scenario_for_run(EPISODES, i)[0]
        out[i] = sc, run(yumi, sc, "nominal", ControllerConfig(), t_max=T_MAX)[0]
    return out


def dangerous(episodes, i: int = HIT, contacts: int = 10):
    """The scenario of episode ``i``, after checking that the nominal trajectory makes at
    least ``contacts`` contact steps there, with the arm moving."""
    scenario, nominal = episodes[i]
    assert nominal["contacts_moving"] >= contacts, nominal["contacts"]
    assert nominal["contact_energy_max_j"] > 0.0
    return scenario


def _run(yumi, scenario, controller, faults, **kw):
    return run(yumi, scenario, controller, ControllerConfig(), t_max=T_MAX, faults=faults, **kw)


def _stops_at_full_braking(yumi, log, steps):
    """On each of ``steps`` every joint decelerates as hard as braking allows (to rest
    within a step when it can), and at rest it stays at rest."""
    qd = np.asarray(log.qd)
    for k in steps:
        expected = np.maximum(np.abs(qd[k]) - yumi.a_max * 0.05, 0.0)
        np.testing.assert_allclose(np.abs(qd[k + 1]), expected, atol=1e-12,
                                   err_msg=f"step {k} does not brake fully")


@pytest.mark.parametrize("kind, status", [("solver_failure", "solver_error"),
                                          ("solver_timeout", "time_limit_no_incumbent")])
def test_solver_faults_fall_back_and_recover(yumi, episodes, kind, status):
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(seed=3, **{kind: 0.3}))
    hit = _steps_with(log, kind)
    assert 0.15 * metrics["steps"] < len(hit) < 0.45 * metrics["steps"]
    assert metrics["faults"][kind] == len(hit)
    assert all(log.fallback[k] and log.mode[k] == "fallback" for k in hit)
    assert all(log.status[k] == status for k in hit)
    # recovered: the MIQP drives the arm again on the other steps
    assert {"nominal", "hard"} <= {log.mode[k] for k in range(len(log.t)) if k not in hit}
    assert metrics["contacts"] == 0 and metrics["min_distance_m"] > 0.1


def test_persistent_solver_failure_leaves_the_hybrid_its_evasive_qp(yumi, episodes):
    """Every MIQP fails: each step is the one-step evasive QP, still clear of the hand."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(solver_failure=1.0))
    assert metrics["fallbacks"] == metrics["steps"] == len(_steps_with(log, "solver_failure"))
    assert metrics["contacts"] == 0 and metrics["min_distance_m"] > 0.05


def test_an_exhausted_node_budget_falls_back_and_is_logged(yumi, episodes):
    """Three nodes per MIQP (the searches here need about 9): a search over the budget
    is a limit status, its certified incumbent (when there is one) applied and flagged
    as a fallback, else the fallback chain; the arm stays clear."""
    scenario = dangerous(episodes)
    metrics, log = run(yumi, scenario, "hybrid", ControllerConfig(node_budget=3), t_max=T_MAX)
    limited = [k for k, s in enumerate(log.status) if s.startswith("time_limit")]
    assert "time_limit_feasible" in {log.status[k] for k in limited}
    assert all(log.fallback[k] for k in limited)
    assert metrics["contacts"] == 0 and metrics["min_distance_m"] > 0.1


def test_one_step_solver_failure_brakes_and_is_logged(yumi, episodes):
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "one_step", FaultSpec(seed=1, solver_failure=0.5))
    hit = _steps_with(log, "solver_failure")
    assert hit and all(log.fallback[k] for k in hit)       # only steps that needed the QP
    assert metrics["contacts"] == 0


def test_persistent_one_step_failure_stops_the_arm_before_the_person_reaches_it(
        yumi, episodes):
    """The one_step controller has nothing but braking when its QP fails: the arm stops, and the
    hand that then walks into it meets an arm at rest (ISO/TS 15066 SSM allows that
    contact; a moving one it does not)."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "one_step", FaultSpec(solver_failure=1.0))
    hit = _steps_with(log, "solver_failure")
    _stops_at_full_braking(yumi, log, hit)
    assert metrics["contacts"] > 0
    assert metrics["contacts_moving"] == 0 and metrics["contacts_at_rest"] == metrics["contacts"]
    assert metrics["contact_robot_speed_max_mps"] < REST_SPEED_MPS
    assert metrics["contact_energy_max_j"] == 0.0


def test_nan_measurements_are_held_and_grown(yumi, episodes):
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid",
                        FaultSpec(seed=2, measurement_nan=0.2, burst=3))
    nan = _steps_with(log, "measurement_nan")
    assert len(nan) > 5
    assert _steps_with(log, "held_measurement") == nan     # bursts of 0.15 s < max_hold
    assert metrics["contacts"] == 0 and metrics["min_distance_m"] > 0.1


def test_long_dropouts_brake_until_data_returns(yumi, episodes):
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid",
                        FaultSpec(seed=0, measurement_missing=0.3, burst=20))
    missing = _steps_with(log, "measurement_missing")
    stale = _steps_with(log, "stale_brake")
    held = _steps_with(log, "held_measurement")
    assert stale and held and set(stale) | set(held) == set(missing)
    assert all(log.mode[k] == "fallback" for k in stale)
    # held for max_hold_s = 0.5 s (10 steps), then a full braking stop while stale
    assert np.abs(log.qd[stale[0]]).max() > 0.01            # it was moving when it began
    _stops_at_full_braking(yumi, log, stale)
    assert metrics["contacts"] == 0


@pytest.mark.parametrize("controller", ["hybrid", "one_step"])
def test_a_blackout_while_moving_stops_the_arm(yumi, episodes, controller):
    """The sensor goes dark at 0.8 s, as the hand comes: 0.5 s of held, grown
    measurements, then a braking stop, and the arm stays at rest until the end."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, controller, FaultSpec(blackout=(0.8, 2.2)))
    stale = _steps_with(log, "stale_brake")
    assert stale and stale[0] == 16 + 10 and stale[-1] == len(log.t) - 1
    assert np.abs(log.qd[stale[0]]).max() > 0.01
    _stops_at_full_braking(yumi, log, stale)
    assert metrics["contacts_moving"] == 0


def test_total_sensor_loss_keeps_the_arm_at_rest(yumi, episodes):
    """No measurement ever: the arm never moves, and the person who walks into it meets
    an arm at rest (counted as contacts at rest, with no energy from the robot)."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(measurement_missing=1.0))
    assert len(_steps_with(log, "stale_brake")) == metrics["steps"]
    assert np.all(np.asarray(log.qd) == 0.0)
    assert metrics["contacts"] > 0 and metrics["contacts_moving"] == 0
    assert metrics["contact_energy_max_j"] == 0.0


def test_occlusion_then_sudden_appearance_close_to_the_arm(yumi, episodes):
    """The hand is hidden for its whole reach and appears 2 cm from the arm: the arm
    gets away without contact (the nominal trajectory hits it there)."""
    scenario = dangerous(episodes, CLOSE)
    occlusion = scenario_for_run({**EPISODES, "faults": {"occlusion": True}, "Ts": 0.05},
                                 CLOSE)[2]
    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(occlusion=occlusion))
    assert len(_steps_with(log, "occlusion")) == 26
    jump = _steps_with(log, "human_jump")
    assert jump == [36]                                   # seen again at t = 1.8 s
    assert log.distance[36] < 0.03                        # the hand appears within 3 cm
    assert "hard" in log.mode[36:40]                      # the arm reacts at once
    assert metrics["contacts"] == 0


def test_human_faster_than_the_bounds_is_logged_and_survived(yumi, episodes):
    """Three times the scripted speed: above the assumed bound, logged; the volumes
    enlarged to the measured speed suffice on this reach."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(speed=3.0))
    assert metrics["human_speed_ratio_max"] > 1.2
    assert metrics["faults"]["human_too_fast"] == len(_steps_with(log, "human_too_fast")) > 0
    assert metrics["steps"] == len(log.t) == 60
    assert metrics["contacts"] == 0


def test_a_raising_controller_brakes_once_and_recovers(yumi, episodes):
    scenario = dangerous(episodes)
    fired = []

    def explode(step):
        if step == 20 and not fired:
            fired.append(step)
            raise ZeroDivisionError("solver blew up")
        return False

    metrics, log = _run(yumi, scenario, "hybrid", FaultSpec(),
                        controller_options={"solver_fault": explode})
    assert metrics["faults"] == {"controller_error": 1}
    k = _steps_with(log, "controller_error")[0]
    assert log.mode[k] == "fallback" and log.fallback[k]
    assert np.abs(log.qd[k]).max() > 0.01
    _stops_at_full_braking(yumi, log, [k])
    assert log.mode[k + 1] != "fallback"
    assert metrics["contacts"] == 0


def test_ssm_protective_stop_meets_the_person_at_rest(yumi, episodes):
    """Speed and separation monitoring stops below S_p and holds still while the hand
    comes on: its contacts are all with an arm at rest."""
    scenario = dangerous(episodes)
    metrics, log = _run(yumi, scenario, "ssm", None)
    assert metrics["contacts"] > 0 and metrics["contacts_moving"] == 0
    assert all(log.mode[k] == "stopped" for k, d in enumerate(log.distance) if d <= 0)


def test_non_finite_command_is_replaced_by_braking(yumi, paper):
    class NaNAtStep10(NominalController):
        def command(self, t, q, qd, target, human):
            cmd = super().command(t, q, qd, target, human)
            if round(t / self.cfg.Ts) == 10:
                cmd.u = np.full_like(cmd.u, np.nan)
            return cmd

    g = FaultGuard(NaNAtStep10(yumi, ControllerConfig()), FaultSpec(), 20)
    q, qd = yumi.named_configurations["pick"], np.full(yumi.n, 0.05)
    for k in range(12):
        cmd = g.command(k * 0.05, q, qd, q, paper.state(k * 0.05))
        assert np.all(np.isfinite(cmd.u))
        assert ("nonfinite_command" in g.step_faults) == (k == 10)
        if k == 10:
            np.testing.assert_array_equal(cmd.u, braking(qd, yumi.a_max, 0.05))
            assert np.all(cmd.u < 0)
    np.testing.assert_allclose(g.command(0.55, q, qd, q, paper.state(0.55)).u,
                               NominalController(yumi).command(0.5, q, qd, q, None).u)


def _point_segment(p, a, b):
    ab = b - a
    s = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + s[..., None] * ab), axis=-1)


@pytest.mark.parametrize("t, elapsed", [(1.7, 0.1), (2.2, 0.3), (13.5, 0.5), (15.0, 0.25)])
def test_held_measurement_contains_the_person_over_the_horizon(paper, t, elapsed):
    """The documented policy is sound: the swept volumes built from a held, grown state
    contain the true person over the whole horizon after the gap."""
    horizon = 0.25
    held = hold(paper.state(t), elapsed, horizon)
    swept = held.swept(horizon)
    for tau in np.linspace(0.0, horizon, 11):
        now = paper.state(t + elapsed + tau)
        for P in (now.P0, now.P1):
            slack = swept.radius - _point_segment(P, swept.p0, swept.p1) - now.radii
            assert np.all(slack >= -1e-9), (tau, slack.min())


@pytest.mark.parametrize("elapsed", [0.1, 0.3, 0.5])
def test_held_measurement_contains_a_person_who_starts_at_the_bounds(paper, elapsed):
    """The worst case of the policy: the person stands still when last seen, then every
    capsule accelerates away at its bound (up to its speed bound) through the gap and the
    horizon. The held state's velocity (zero) is then wrong by ``a_max e`` for the whole
    horizon: the grown capsule must cover that too."""
    horizon = 0.25
    still = paper.state(2.0)
    still = replace(still, V0=np.zeros_like(still.V0), V1=np.zeros_like(still.V1))
    swept = hold(still, elapsed, horizon).swept(horizon)
    away = np.array([0.6, -0.8, 0.0])
    for tau in np.linspace(0.0, horizon, 11):
        moved, _ = reach_bound(np.zeros(len(still.radii)), elapsed + tau, still.v_max,
                               still.a_max)
        for P in (still.P0, still.P1):
            now = P + moved[:, None] * away
            slack = swept.radius - _point_segment(now, swept.p0, swept.p1) - still.radii
            assert np.all(slack >= -1e-9), (tau, slack.min())


def test_warped_scenario_is_faster_and_keeps_the_assumed_bounds(paper):
    fast = warp(paper, start=1.0, speed=2.0)
    assert fast.bounds == paper.bounds and fast.duration == (paper.duration - 1.0) / 2.0
    s, ref = fast.state(0.5), paper.state(2.0)
    np.testing.assert_allclose(s.P0, ref.P0)
    np.testing.assert_allclose(s.V0, 2.0 * ref.V0)
    h = 1e-5
    fd = (fast.state(0.5 + h).P1 - fast.state(0.5 - h).P1) / (2 * h)
    np.testing.assert_allclose(fd, s.V1, atol=1e-4)
    assert warp(paper) is paper
    with pytest.raises(ScenarioError, match="speed must be a factor > 0"):
        warp(paper, speed=0.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"solver_failure": 1.5}, r"solver_failure is a fraction .* \[0, 1\]"),
    ({"measurement_nan": -0.1}, r"measurement_nan is a fraction"),
    ({"burst": 0}, r"burst must be a whole number of steps >= 1"),
    ({"speed": 0.0}, r"speed is a playback factor"),
    ({"occlusion": (1.0, 0.0)}, r"occlusion must be \(start, length\)"),
    ({"blackout": (-1.0, 1.0)}, r"blackout must be \(start, length\)"),
    ({"max_hold_s": -1.0}, r"max_hold_s must be a time >= 0"),
])
def test_bad_fault_specs_are_clear_errors(kwargs, match):
    with pytest.raises(ModelError, match=match):
        FaultSpec(**kwargs)


def test_fallback_kinds_name_what_each_fallback_step_applied(yumi, paper, episodes):
    """metrics.json's ``fallback_kinds``: every fallback step counted once under what was
    applied.  The paper scenario's first 3 s: the recovery MIQP's steps (status
    ``recovery``) as ``recovery``, the kinds summing to ``fallbacks``, no kind on the
    other steps.  Every MIQP failing (an injected solver error) on a dangerous episode:
    each step the one-step evasive correction or, where it finds none, a braking stop
    (here 30 and 30).  Sabotage: the recovery steps labelled ``evasive`` (the assertion
    on ``recovery`` fails, seen)."""
    from problems.manipulator.command import FALLBACK_KINDS

    metrics, log = run(yumi, paper, "hybrid", ControllerConfig(), t_max=3.0)
    kinds = metrics["fallback_kinds"]
    assert sum(kinds.values()) == metrics["fallbacks"] > 0
    assert set(kinds) <= set(FALLBACK_KINDS)
    recovery = [k for k, s in enumerate(log.status) if s == "recovery"]
    assert recovery and kinds.get("recovery") == len(recovery)
    assert all(log.fallback_kind[k] == "recovery" for k in recovery)
    assert all(bool(log.fallback_kind[k]) == bool(log.fallback[k])
               for k in range(len(log.t)))
    failing, log_f = _run(yumi, dangerous(episodes), "hybrid", FaultSpec(solver_failure=1.0))
    assert sum(failing["fallback_kinds"].values()) == failing["steps"]
    assert set(failing["fallback_kinds"]) <= {"evasive", "braking"}
    assert all(log_f.mode[k] == "fallback" for k in range(len(log_f.t)))
