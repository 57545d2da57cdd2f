"""The manipulator instance: the layer derives eq. 6, short closed loops, faults, CLI."""

import json

import numpy as np
import pytest

from problems.manipulator import ControllerConfig, manipulator_mpc
from problems.manipulator.hybrid_model import manipulator_system
from problems.manipulator.study import run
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


@pytest.mark.parametrize("controller", ["hybrid", "one_step"])
def test_short_closed_loop_is_safe_near_the_human(yumi, paper, controller):
    """The first visit of the paper scenario: a hand in the workspace from 1.5 s."""
    metrics, _ = _short(yumi, paper, controller, 6.0)
    assert metrics["contacts"] == 0, metrics
    assert metrics["min_distance_m"] > 0.05


@pytest.mark.parametrize("controller", ["hybrid", "scaling", "one_step", "ssm"])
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
    metrics, _ = _short(yumi, paper, "one_step", 1.0)
    keys = {"task_time_s", "completed", "steps", "mode_fraction", "min_distance_m", "contacts",
            "time_below_sp_s", "solve_time_ms", "step_time_ms", "fallbacks", "backend",
            "robot", "scenario"}
    assert keys <= set(metrics)
    assert set(metrics["mode_fraction"]) == {"nominal", "avoidance"}
    json.dumps(metrics)


def test_run_command_writes_results(tmp_path):
    from problems.manipulator.study.cli import run_command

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


def _free_space_step(robot, cfg, allow=None):
    """One MIQP step far from the goal, nobody near (empty rows), nominal at rest."""
    from problems.manipulator.safety import PAD_H

    n = robot.n
    mpc = manipulator_mpc(robot.q_lower, robot.q_upper, robot.v_max, robot.a_max, cfg)
    q = np.clip(np.zeros(n), robot.q_lower, robot.q_upper)
    u_nom = np.zeros((cfg.N, n))
    params = {"u_nom": u_nom, "u_dodge": u_nom, "q_f": q + 0.8, "q_now": q,
              "E": np.zeros((cfg.max_pairs, n)), "H": np.full(cfg.max_pairs, PAD_H)}
    if allow is not None:
        params["allow"] = allow
    _, sol = mpc.step(np.concatenate([q, np.zeros(n)]), params)
    assert sol.status.value == "optimal"
    return sol.variables["d1"].ravel() + sol.variables["d2"].ravel()


def test_corrective_gate_keeps_the_nominal_mode_when_it_is_safe(yumi):
    """With a strong tracking weight the hard mode outruns the nominal trajectory in free
    space; the gate (corrective modes only when the nominal sequence breaks a row) stops
    that, and an open gate changes nothing."""
    strong = ControllerConfig(w_q=100.0)
    assert _free_space_step(yumi, strong)[0] == pytest.approx(1.0)
    gated = strong.with_(gate_corrective=True)
    assert np.allclose(_free_space_step(yumi, gated, allow=0.0), 0.0)
    assert np.allclose(_free_space_step(yumi, gated, allow=1.0), _free_space_step(yumi, strong))


def test_nominal_is_safe_checks_every_stage():
    from problems.manipulator.hybrid_model import nominal_is_safe

    Ts, N = 0.05, 5
    u = np.ones((N, 1))                      # 1 rad/s^2 from rest: dq_h = (h Ts)^2 / 2
    dq_last = 0.5 * (N * Ts) ** 2
    E = np.array([[1.0]])
    assert nominal_is_safe(np.zeros(1), np.zeros(1), u, E, np.array([dq_last + 1e-6]), Ts)
    assert not nominal_is_safe(np.zeros(1), np.zeros(1), u, E, np.array([dq_last - 1e-6]), Ts)
    per_stage = np.full((N, 1), 1.0)
    per_stage[2] = 0.5 * (3 * Ts) ** 2 - 1e-6    # only stage 3 is cut
    assert not nominal_is_safe(np.zeros(1), np.zeros(1), u, E, per_stage, Ts)


def _numpy_avoidance_qp(robot, cfg, q, qd, q_f, E, H, u_ref=None, rho=1e4):
    """The one-step avoidance QP written out in numpy, in DAQP's layout: a reference that
    shares no code with problems.manipulator.avoidance (its CasADi expressions), its
    slacks unbounded above (the avoidance's SLACK_MAX must never be active)."""
    Ts, n, m = cfg.Ts, robot.n, len(H)
    a = 0.5 * Ts ** 2
    q1_free = q + Ts * qd
    Hqp = np.zeros((n + m, n + m))
    Hqp[n:, n:] = 2 * rho * np.eye(m)
    if u_ref is None:
        Hqp[:n, :n] = 2 * (cfg.w_q * a * a + cfg.w_f + cfg.w_qd * Ts * Ts) * np.eye(n)
        f = np.r_[2 * cfg.w_q * a * (q1_free - q_f) + 2 * cfg.w_qd * Ts * qd, np.zeros(m)]
    else:
        Hqp[:n, :n] = 2 * np.eye(n)
        f = np.r_[-2 * u_ref, np.zeros(m)]
    A = np.block([[E * a, -np.eye(m)], [Ts * np.eye(n), np.zeros((n, m))],
                  [a * np.eye(n), np.zeros((n, m))]])
    bu = np.r_[robot.a_max, np.full(m, 1e30), H - E @ (Ts * qd), robot.v_max - qd,
               robot.q_upper - q1_free]
    bl = np.r_[-robot.a_max, np.zeros(m), np.full(m, -1e30), -robot.v_max - qd,
               robot.q_lower - q1_free]
    return Hqp, f, A, bu, bl


def test_one_step_avoidance_equals_an_independent_numpy_qp(yumi):
    """Both forms of the one-step QP (through the backend registry) against the same QP
    written in numpy and solved by bare daqp.solve, at states where the safety rows,
    their slacks, the acceleration, velocity and position limits are active, and where
    no acceleration within the limits keeps the position limits (both say infeasible)."""
    import daqp

    from problems.manipulator.avoidance import one_step_avoidance
    from problems.manipulator.safety import safety_rows

    cfg = ControllerConfig()
    rng = np.random.default_rng(3)
    active = {"rows": 0, "slack": 0, "a_max": 0, "v_max": 0, "q_limits": 0, "infeasible": 0}
    for k in range(12):
        q = yumi.q_lower + (0.3 + 0.4 * rng.random(yumi.n)) * (yumi.q_upper - yumi.q_lower)
        qd = (rng.random(yumi.n) - 0.5) * yumi.v_max
        if k % 4 == 1:                          # at the velocity limits
            qd = np.sign(qd) * 0.99 * yumi.v_max
        if k % 4 == 2:                          # 1 mm below the upper limits, moving up
            q, qd = yumi.q_upper - 1e-3, 0.01 * yumi.v_max
        if k % 4 == 3:                          # too fast to stop before the limits
            q, qd = yumi.q_upper - 2e-3, 0.1 * yumi.v_max
        q_f = np.clip(q + rng.normal(0, 0.5, yumi.n), yumi.q_lower, yumi.q_upper)
        geo = yumi.snapshot(q)
        shift = (rng.random(3) - 0.5) * 0.1     # a hand at about the capsules' surface
        S0, S1 = geo.P0[2:4] + shift, geo.P1[2:4] + shift
        rows = safety_rows(geo, S0, S1, np.full(2, 0.05), cfg)
        u_ref = (rng.random(yumi.n) - 0.5) * 2 * yumi.a_max if k % 2 else None
        u, ok = one_step_avoidance(yumi, cfg, q, qd, q_f, rows, u_ref=u_ref)
        x, _, flag, _ = daqp.solve(*_numpy_avoidance_qp(yumi, cfg, q, qd, q_f, rows.E,
                                                         rows.H, u_ref))
        assert ok == (flag == 1)                 # infeasible is a status, both agree
        if not ok:
            active["infeasible"] += 1
            continue
        np.testing.assert_allclose(u, x[:yumi.n], rtol=0, atol=1e-9)
        step = cfg.Ts * qd + 0.5 * cfg.Ts ** 2 * u
        used = rows.H < 1e3
        active["rows"] += bool(np.any(rows.E[used] @ step >= rows.H[used] - 1e-9))
        active["slack"] += bool(np.any(x[yumi.n:] > 1e-9))
        active["a_max"] += bool(np.any(np.abs(u) >= yumi.a_max - 1e-9))
        active["v_max"] += bool(np.any(np.abs(qd + cfg.Ts * u) >= yumi.v_max - 1e-9))
        active["q_limits"] += bool(np.any(q + step >= yumi.q_upper - 1e-9))
    assert min(active.values()) > 0, active


def test_dodge_pinv_is_numpys_pinv_bit_for_bit():
    """safety_field.pinv (NumPy's SVD kernel without its wrappers) gives
    ``np.linalg.pinv``'s bits, on full-rank, rank-deficient (the cut-off) and strided
    matrices, and NumPy's error on a NaN."""
    from problems.manipulator.safety_field import pinv

    rng = np.random.default_rng(3)
    for trial in range(400):
        m, n = int(rng.integers(1, 5)), int(rng.integers(1, 9))
        a = rng.standard_normal((m, n)) * 10.0 ** rng.integers(-3, 3)
        if trial % 3 == 0 and m > 1:             # a row nearly (or exactly) a multiple
            a[-1] = 1.7 * a[0] + (1e-7 * rng.standard_normal(n) if trial % 2 else 0.0)
        if trial % 5 == 0 and n > 2:
            a = a[:, ::2]                          # a strided view
        for rcond in (1e-4, 1e-15):
            assert np.array_equal(pinv(a, rcond), np.linalg.pinv(a, rcond=rcond))
    bad = np.ones((3, 7))
    bad[1, 2] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        pinv(bad, 1e-4)
