"""The manipulator instance: the layer derives eq. 6, short closed loops, faults, CLI."""

import json

import numpy as np
import pytest

from problems.manipulator import ControllerConfig, manipulator_mpc, run
from problems.manipulator.hybrid_model import manipulator_system
from robots import load_robot
from robots.human import load_scenario


def test_big_m_rows_of_d2_f_come_from_the_layer(yumi):
    cfg = ControllerConfig()
    system = manipulator_system(yumi.q_lower, yumi.q_upper, yumi.v_max, yumi.a_max, cfg)
    # the declaration holds the product, not its rows: the only constraint is safety
    assert [c.name for c in system.constraints] == ["safety"]
    assert len(system.products) == 1 and system.products[0].z.name == "z"
    full = manipulator_mpc(yumi.q_lower, yumi.q_upper, yumi.v_max, yumi.a_max, cfg,
                           eliminate=False)
    M = cfg.Ts * yumi.a_max
    recs = [r for r in full.big_m if r.kind == "product"]
    assert len(recs) == yumi.n
    for i, rec in enumerate(recs):
        assert rec.M == pytest.approx(M[i]) and rec.m == pytest.approx(-M[i])
        assert rec.sources[0][0] == f"f[{i}]" and rec.rows == 4        # eq. 6: four rows
    reduced = manipulator_mpc(yumi.q_lower, yumi.q_upper, yumi.v_max, yumi.a_max, cfg)
    elim = [r for r in reduced.big_m if r.kind == "product (factor eliminated)"]
    assert [r.M for r in elim] == pytest.approx(list(M)) and all(r.rows == 2 for r in elim)
    assert "f" not in reduced.reduced.system.variables


def _short(robot, scenario, controller, t_max, **cfg):
    return run(robot, scenario, controller, ControllerConfig(**cfg), t_max=t_max)


@pytest.mark.parametrize("controller", ["hybrid", "baseline"])
def test_short_closed_loop_is_safe_near_the_human(yumi, paper, controller):
    """The first visit of the paper scenario: a hand in the workspace from 1.5 s."""
    metrics, _ = _short(yumi, paper, controller, 6.0)
    assert metrics["contacts"] == 0, metrics
    assert metrics["min_distance_m"] > 0.05


@pytest.mark.parametrize("controller", ["hybrid", "baseline", "ssm"])
def test_short_closed_loop_makes_progress(yumi, controller):
    """A person walking past: every controller gets well on its way to the place."""
    metrics, log = _short(yumi, load_scenario("pass_by"), controller, 4.0)
    place = yumi.named_configurations["place"]
    start = np.abs(np.asarray(log.q[0]) - place).max()
    assert np.abs(np.asarray(log.q[-1]) - place).max() < 0.75 * start, metrics
    assert metrics["contacts"] == 0


def test_hybrid_uses_every_mode_near_the_human(yumi, paper):
    _, log = _short(yumi, paper, "hybrid", 16.0)
    used = set(log.mode)
    assert {"nominal", "hard"} <= used
    assert "soft" in used, f"soft mode never chosen in 16 s: {sorted(used)}"


def test_nominal_controller_is_dangerous_on_the_paper_scenario(yumi, paper):
    metrics, _ = _short(yumi, paper, "nominal", 8.0)
    assert metrics["contacts"] > 0 or metrics["time_below_sp_s"] > 0


def test_solver_failure_brakes_to_rest_and_is_logged(yumi, paper, caplog):
    cfg = ControllerConfig()
    fails_after = 10
    metrics, log = run(yumi, paper, "hybrid", cfg, t_max=1.5,
                       controller_options={"solver_fault": lambda k: k > fails_after})
    steps = metrics["steps"]
    assert metrics["fallbacks"] == steps - fails_after
    assert all(m == "fallback" for m in log.mode[fails_after:])
    assert np.abs(log.qd[-1]).max() < 1e-9          # braked to a full stop
    assert "solver fault injected" in caplog.text
    assert metrics["contacts"] == 0


def test_metrics_have_the_documented_keys(yumi, paper):
    metrics, _ = _short(yumi, paper, "baseline", 1.0)
    keys = {"task_time_s", "completed", "steps", "mode_fraction", "min_distance_m", "contacts",
            "time_below_sp_s", "solve_time_ms", "step_time_ms", "fallbacks", "backend",
            "robot", "scenario"}
    assert keys <= set(metrics)
    assert set(metrics["mode_fraction"]) == {"nominal", "avoidance"}
    json.dumps(metrics)


def test_run_command_writes_results(tmp_path):
    from problems.manipulator.cli import run_command

    out = tmp_path / "run"
    code = run_command(["manipulator", "--scenario", "pass_by", "--controller", "hybrid",
                        "--t-max", "1.0", "--out", str(out), "--quiet"])
    assert code == 0
    for name in ("metrics.json", "trajectory.npz", "joints.png", "modes.png", "distance.png",
                 "solve_times.png"):
        assert (out / name).stat().st_size > 0, name
    data = np.load(out / "trajectory.npz")
    assert {"time", "q", "qdot", "u", "modes", "distances"} <= set(data.files)


def test_bad_settings_are_clear_errors():
    from toolbox.errors import ModelError

    with pytest.raises(ModelError, match="N must be a positive integer"):
        ControllerConfig(N=0)
    with pytest.raises(ModelError, match="unknown controller setting"):
        ControllerConfig().with_(horizon=3)
    with pytest.raises(ModelError, match="w_f must be >= 0"):
        ControllerConfig(w_f=-1.0)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_other_robots_run_the_same_controller(name):
    """Panda and UR5 from example-robot-data, task derived at the YuMi task's positions."""
    from problems.manipulator.task import PICK_XYZ, PLACE_XYZ, task_configurations

    robot = load_robot(name)
    confs = task_configurations(robot)
    np.testing.assert_allclose(robot.snapshot(confs["pick"]).ee_position, PICK_XYZ, atol=1e-4)
    np.testing.assert_allclose(robot.snapshot(confs["place"]).ee_position, PLACE_XYZ,
                               atol=1e-4)
    # the passer-by walks straight at these taller arms: progress while far, safe when near
    metrics, log = _short(robot, load_scenario("pass_by"), "hybrid", 5.0)
    assert metrics["contacts"] == 0 and metrics["min_distance_m"] > 0.05
    k = int(1.4 / 0.05)
    start = np.abs(np.asarray(log.q[0]) - confs["place"]).max()
    assert np.abs(np.asarray(log.q[k]) - confs["place"]).max() < 0.9 * start
    assert np.all(np.abs(np.asarray(log.qd)) <= robot.v_max + 1e-9)
