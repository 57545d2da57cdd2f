"""The exported C step (toolbox.export) against the Python controller (daqp backend).

Bemporad-Morari, N = 5: 200 initial states through ``make check`` (C) and through the
loaded shared library, a 20-step closed loop, and the skipped regeneration.  Skipped,
with the reason, when gcc/make or DAQP's source distribution cannot be had.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from problems.bemporad_morari import build as build_problem
from problems.bemporad_morari import rotation
from toolbox import export
from toolbox.mpc import HybridMPC

N = 5
STATES = 200


def _mpc() -> HybridMPC:
    p = build_problem(N)
    return HybridMPC(p.system, p.cost, N, eliminate=False, backend="daqp")


def _states() -> np.ndarray:
    return np.random.default_rng(7).uniform(-10.0, 10.0, size=(STATES, 2))


def build_tools_or_skip():
    """DAQP's source folder, or skip (with the reason) when gcc, make or the DAQP source
    distribution is missing."""
    for tool in ("gcc", "make"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: the export test needs the system C compiler")
    try:
        return export.daqp_source()
    except export.ExportError as err:
        pytest.skip(f"DAQP source distribution unavailable: {err}")


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """Generate and build once per session: (mpc, folder, make output)."""
    src = build_tools_or_skip()
    mpc = _mpc()
    out = tmp_path_factory.mktemp("export") / "bm"
    gen = export.generate(mpc, out, "bm", daqp_source_path=src, test_states=_states())
    assert gen.regenerated
    log = export.build(out, check=True)
    return mpc, out, log


def _same(u, modes, cost, u_ref, modes_ref, cost_ref) -> bool:
    if np.all(np.abs(u - u_ref) <= 1e-8) and np.array_equal(modes, modes_ref):
        return True
    return abs(cost - cost_ref) <= 1e-6 * max(1.0, abs(cost_ref))


def test_make_check_matches_python(exported):
    _, _, log = exported
    found = re.search(r"matched (\d+) of (\d+)", log)
    assert found, log
    assert found.group(1) == found.group(2) == str(STATES), log


def test_check_times_reads_the_check_program(exported):
    _, out, _ = exported
    t = export.check_times(out, "bm", repeats=2)
    assert (t.matched, t.total, t.repeats) == (STATES, STATES, 2)
    assert 0 < t.median_us <= t.p99_us <= t.max_us
    (out / "testvectors.txt").rename(out / "vectors.moved")
    try:
        with pytest.raises(export.ExportError, match="no timing"):
            export.check_times(out, "bm")
    finally:
        (out / "vectors.moved").rename(out / "testvectors.txt")


def test_check_times_without_a_build_names_the_fix(tmp_path):
    with pytest.raises(export.ExportError, match="toolbox.export.build"):
        export.check_times(tmp_path, "bm")


def test_known_optimum(exported):
    _, out, _ = exported
    ctrl = export.load(out)
    u, modes, cost = ctrl.step([1.0, 0.0])
    assert ctrl.status == 0
    assert cost == pytest.approx(1.50477305, abs=1e-8)
    assert modes.shape == (N, 2)


def test_loaded_library_matches_python(exported):
    mpc, out, _ = exported
    ctrl = export.load(out)
    mismatches = []
    for k, x0 in enumerate(_states()):
        sol = mpc.solve(x0)
        ctrl.reset()
        u, modes, cost = ctrl.step(x0)
        bad = _mismatch(k, mpc, sol, ctrl.status, u, modes, cost)
        if bad:
            mismatches.append(bad)
    assert not mismatches, mismatches[:5]


def _mismatch(k, mpc, sol, status, u, modes, cost):
    """Why step ``k`` of the C library (``status``, ``u``, ``modes``, ``cost``) disagrees
    with Python's solution ``sol``, or None when they agree (both without a solution, or
    the same first input, modes and cost)."""
    if not sol.ok:
        return (k, "python found no solution") if status == 0 else None
    if status != 0:
        return (k, f"C status {status}")
    if not _same(u, modes, cost, mpc.first_input(sol), np.asarray(sol.modes), sol.cost):
        return (k, u, mpc.first_input(sol), cost, sol.cost)
    return None


def _plant(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    A = rotation(np.pi / 3) if x[0] >= 0 else rotation(-np.pi / 3)
    return A @ x + np.array([0.0, 1.0]) * u[0]


def test_closed_loop_equals_python(exported):
    _, out, _ = exported
    mpc = _mpc()
    ctrl = export.load(out)
    x_py = x_c = np.array([-8.0, -2.0])   # stays out of the gap -1e-6 < x1 < 0
    for _ in range(20):
        u_py, sol = mpc.step(x_py)
        u_c, modes, cost = ctrl.step(x_c)
        assert ctrl.status == 0 and sol.ok
        assert np.allclose(u_c, u_py, atol=1e-8, rtol=0)
        # near the origin a late stage's region can be a tie (equal costs)
        assert np.array_equal(modes, np.asarray(sol.modes)) or \
            abs(cost - sol.cost) <= 1e-6 * max(1.0, abs(sol.cost))
        assert cost == pytest.approx(sol.cost, rel=1e-6, abs=1e-9)
        x_py, x_c = _plant(x_py, u_py), _plant(x_c, u_c)
    assert np.allclose(x_c, x_py, atol=1e-8, rtol=0)


def test_regeneration_skipped_when_unchanged(exported):
    _, out, _ = exported
    stamp = (out / "bm.c").stat().st_mtime_ns
    again = export.generate(_mpc(), out, "bm", test_states=_states())
    assert not again.regenerated
    assert (out / "bm.c").stat().st_mtime_ns == stamp
    listed = (out / "FILES.txt").read_text().split()
    assert "bm.h" in listed and all((out / f).is_file() for f in listed)


def test_applied_input_is_the_first_stage_decision():
    from toolbox.export.describe import _applied_input_index

    mpc = _mpc()
    idx, scale = _applied_input_index(mpc)
    assert idx.tolist() == [0] and scale.tolist() == [1.0]


def test_missing_compiler_names_the_fix(tmp_path, monkeypatch):
    (tmp_path / "Makefile").write_text("all:\n")
    monkeypatch.setattr(shutil, "which", lambda tool: None)
    with pytest.raises(export.ExportError, match="install"):
        export.build(tmp_path)


def test_bad_daqp_source_path(tmp_path):
    with pytest.raises(export.ExportError, match="no DAQP C sources"):
        export.daqp_source(tmp_path)


def test_cli_export_writes_sources(exported, tmp_path, capsys):
    from toolbox.cli import main

    out = tmp_path / "cli"
    assert main(["export", "bemporad_morari", "--horizon", "3", "--out", str(out),
                 "--no-build"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (out / "bemporad_morari.h").is_file() and (out / "Makefile").is_file()


def test_changed_controller_regenerates(exported, tmp_path):
    p = build_problem(3)
    mpc = HybridMPC(p.system, p.cost, 3, eliminate=False)
    states = np.array([[1.0, 0.0], [2.0, -1.0]])
    first = export.generate(mpc, tmp_path, "bm3", test_states=states)
    same = export.generate(mpc, tmp_path, "bm3", test_states=states)
    other = HybridMPC(p.system, p.cost, 4, eliminate=False)
    changed = export.generate(other, tmp_path, "bm3", test_states=states)
    assert first.regenerated and not same.regenerated and changed.regenerated
    assert first.digest == same.digest != changed.digest


# ---- the manipulator (YuMi-left, paper scenario): MIQP step, recovery, safety rows,
# ---- dodge configuration q_ev, evasive QP, braking ----

RECORD_S = 12.0          # 241 recorded steps (with the start-up step)


@pytest.fixture(scope="session")
def manipulator_export():
    """Record a short closed loop of the paper scenario and export the manipulator once;
    the folder is cached across sessions (regeneration and make are skipped when the
    hash matches), under a lock against concurrent sessions."""
    import fcntl

    from problems.manipulator.study.export import export_manipulator, record_run
    from robots import load_robot
    from robots.human import load_scenario
    from toolbox.export.daqp_source import cache_dir

    src = build_tools_or_skip()
    robot = load_robot("yumi_left")
    scenario = load_scenario("paper")
    rec, metrics = record_run(robot, scenario, t_max=RECORD_S)
    # the key names the export's layout and test vectors (v2: dodge/ and fallback/
    # added; v3: the evasive QP's reference solved through the backend registry, its
    # vectors differ from v2's in the last bits; v4: generator 5, the step's tree
    # option), so that branches with others do not
    # regenerate each other's cached folder
    out = cache_dir() / "tests" / "manipulator-export-v4"
    out.mkdir(parents=True, exist_ok=True)
    with open(out.parent / "manipulator-export.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        gens = export_manipulator(out, robot, recording=rec, daqp_source=src)
    return robot, scenario, rec, out, gens


def test_manipulator_recording_is_long_enough(manipulator_export):
    _, _, rec, _, _ = manipulator_export
    assert len(rec.step) >= 200 and len(rec.rows) >= 200 and len(rec.dodge) == len(rec.step)
    assert rec.recovery, "the recorded stretch should exercise the recovery problem"


def test_manipulator_make_check_matches_python(manipulator_export):
    _, _, rec, _, gens = manipulator_export
    found = re.findall(r"matched (\d+) of (\d+)", gens["log"])
    assert [int(a) for a, _ in found] == [int(b) for _, b in found], gens["log"]
    k = len(rec.dodge)
    assert [int(b) for _, b in found] == [len(rec.step), len(rec.recovery), len(rec.rows),
                                          k, k, k + 3]


def _compare_steps(mpc, ctrl, cases):
    bad, modes_seen = [], set()
    for k, (x0, params, prev) in enumerate(cases):
        sol = mpc.solve(x0, params, previous=prev)
        pvec = mpc.parameter_vector(x0, params, prev)
        u, modes, cost = ctrl.raw_step(x0, pvec[len(x0):])
        if sol.ok and ctrl.status == 0:
            modes_seen.add(tuple(modes[0]))
        mismatch = _mismatch(k, mpc, sol, ctrl.status, u, modes, cost)
        if mismatch:
            bad.append(mismatch)
    return bad, modes_seen


def test_manipulator_step_from_c_matches_python(manipulator_export):
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.exported import FOLDERS

    robot, _, rec, out, _ = manipulator_export
    py = HybridController(robot)
    bad, seen = _compare_steps(py.mpc, export.load(out / FOLDERS["step"]), rec.step)
    assert not bad, bad[:3]
    bad, seen_rec = _compare_steps(py.recovery, export.load(out / FOLDERS["recovery"]),
                                   rec.recovery)
    assert not bad, bad[:3]
    # first-stage modes (d1, d2): nominal, soft and hard all exercised
    assert {(0, 0), (1, 0), (0, 1)} <= {tuple(map(int, m)) for m in seen | seen_rec}


def test_manipulator_rows_from_c_equal_python(manipulator_export):
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.exported import FOLDERS
    from problems.manipulator.safety import safety_rows

    robot, _, rec, out, _ = manipulator_export
    cfg = ControllerConfig()
    lib = export.load_clearance(out / FOLDERS["rows"])
    used = 0
    for q, S0, S1, SR in rec.rows:
        ref = safety_rows(robot.snapshot(q), S0, S1, SR, cfg)
        E, H, pairs = lib.rows(q, S0, S1, SR)
        np.testing.assert_allclose(E, ref.E, rtol=0, atol=1e-9)
        np.testing.assert_allclose(H, ref.H, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(pairs, ref.pairs)
        pd = lib.pair_data()
        np.testing.assert_allclose(pd["distance"], ref.distances.distance, atol=1e-9)
        np.testing.assert_allclose(pd["jacobian"], ref.jacobians, atol=1e-9)
        used += len(pairs)
    assert used > 0, "the recorded stretch never brought the human within the cutoff"


def test_manipulator_dodge_from_c_equals_python(manipulator_export):
    """q_ev (eq. 4) of the C library on every recorded evaluation, to 1e-9 rad, with the
    kinetostatic field active in many of them."""
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.exported import FOLDERS
    from problems.manipulator.safety import safety_rows
    from problems.manipulator.safety_field import safety_field_torque
    from problems.manipulator.study.export import reference_parts
    from toolbox.export.clearance import obstacle_array
    from toolbox.export.library import load_library

    robot, _, rec, out, _ = manipulator_export
    cfg = ControllerConfig()
    lib = load_library(out / FOLDERS["dodge"])
    with_field = moved = 0
    for q, qd, q_f, S0, S1, SR in rec.dodge:
        ref = reference_parts(robot, cfg, q, qd, q_f, S0, S1, SR)
        q_ev = lib.manipulator_dodge(q, qd, q_f, obstacle_array(S0, S1, SR).T)
        np.testing.assert_allclose(q_ev, ref["q_ev"], rtol=0, atol=1e-9)
        geo = robot.snapshot(q)
        field = safety_field_torque(geo, safety_rows(geo, S0, S1, SR, cfg), qd, cfg)
        with_field += bool(np.any(field != 0))
        moved += bool(np.any(np.abs(q_ev - q) > 1e-3))
    assert with_field >= 20 and moved >= 20, (with_field, moved)


def test_manipulator_fallback_from_c_equals_python(manipulator_export):
    """The evasive QP and the braking stop of the C library on the recorded states."""
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.exported import FOLDERS
    from problems.manipulator.study.export import reference_parts
    from toolbox.export.library import load_library

    robot, _, rec, out, _ = manipulator_export
    cfg = ControllerConfig()
    lib = load_library(out / FOLDERS["fallback"])
    constrained = 0
    for q, qd, q_f, S0, S1, SR in rec.dodge:
        ref = reference_parts(robot, cfg, q, qd, q_f, S0, S1, SR)
        u, flag = lib.manipulator_evasive(q, qd, q_f, ref["E"], ref["H"])
        u_ref, ok = ref["evasive"]
        assert (flag == 1) == ok
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9)
        q1_step = cfg.Ts * np.asarray(qd) + 0.5 * cfg.Ts ** 2 * u
        constrained += bool(np.any(ref["E"] @ q1_step > ref["H"] - 1e-9) or
                            np.any(np.abs(u) > robot.a_max - 1e-9))
        np.testing.assert_allclose(lib.manipulator_brake(qd), ref["brake"], rtol=0,
                                   atol=1e-12)
    assert constrained > 0, "no recorded state makes a constraint of the evasive QP active"
    np.testing.assert_array_equal(lib.manipulator_brake(np.zeros(robot.n)), 0.0)


def test_manipulator_closed_loop_on_c_library(manipulator_export):
    """The paper scenario on the loaded C libraries (MIQPs, rows, q_ev, fallbacks):
    same task time, modes and path."""
    from problems.manipulator.exported import CHybridController
    from problems.manipulator.study.run import run

    robot, scenario, _, out, _ = manipulator_export
    m_py, log_py = run(robot, scenario, "hybrid")
    m_c, log_c = run(robot, scenario, CHybridController,
                     controller_options={"export_dir": out})
    assert m_py["completed"] and m_c["completed"]
    assert m_c["task_time_s"] == m_py["task_time_s"]
    assert m_c["mode_fraction"] == m_py["mode_fraction"]
    assert m_c["contacts"] == 0
    assert log_c.mode == log_py.mode
    np.testing.assert_allclose(np.asarray(log_c.q), np.asarray(log_py.q), atol=1e-6)


def test_exported_mpc_refuses_another_controller(manipulator_export, exported):
    _, out, _ = exported
    from problems.manipulator.controllers import HybridController

    robot = manipulator_export[0]
    with pytest.raises(export.ExportError, match="another controller"):
        export.ExportedMPC(HybridController(robot).mpc, out)


def test_cli_export_manipulator_unchanged(manipulator_export, capsys):
    """``hmpc export manipulator`` on the cached folder: nothing regenerated."""
    from toolbox.cli import main

    _, _, _, out, _ = manipulator_export
    assert main(["export", "manipulator", "--out", str(out), "--record-s", str(RECORD_S),
                 "--no-build"]) == 0
    text = capsys.readouterr().out
    assert text.count("unchanged (same hash)") == 5, text


def _doc_block(lang: str, needle: str) -> str:
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "export.md").read_text()
    blocks = [b for b in re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S) if needle in b]
    assert len(blocks) == 1, f"docs/export.md should have one {lang} block with {needle}"
    return blocks[0]


def _docs_program(out, tmp_path):
    """The C++ control step of docs/export.md compiled against the five libraries."""
    import subprocess

    from problems.manipulator.exported import FOLDERS

    if shutil.which("g++") is None:
        pytest.skip("g++ not found")
    src = tmp_path / "step.cpp"
    src.write_text(_doc_block("cpp", "manipulator_rows"))
    exe = tmp_path / "step"
    keys = ("step", "recovery", "rows", "dodge", "fallback")
    names = ("manipulator", "manipulator_recovery", "manipulator_rows", "manipulator_dodge",
             "manipulator_fallback")
    dirs = [out / FOLDERS[k] for k in keys]
    libs = [d / f"lib{n}.a" for d, n in zip(dirs, names, strict=True)]
    build = subprocess.run(["g++", "-std=c++17", "-O2", str(src), *[f"-I{d}" for d in dirs],
                            *map(str, libs), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    return exe


def _run_docs_program(exe, q, qd, q_f, S0, S1, SR, prev, u_nom, u_dodge):
    import subprocess

    from toolbox.export.clearance import obstacle_array

    def text(values) -> str:
        return " ".join(repr(float(v)) for v in np.asarray(values, float).reshape(-1))

    sensing = [*q, *qd, *obstacle_array(S0, S1, SR).reshape(-1), *q_f,
               *(prev if prev is not None else np.zeros(2))]
    stdin = f"{text(sensing)} {0 if prev is None else 1} {text(u_nom)} {text(u_dodge)}"
    run = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    fields = run.stdout.split()
    i, j = fields.index("q_ev"), fields.index("a")
    return fields[1], np.array(fields[i + 1:j], float), np.array(fields[j + 1:], float)


def _python_chain(py, robot, cfg, q, qd, q_f, S0, S1, SR, params, prev):
    """The Python controller's answer at one state, branch by branch (HybridController
    .command and ._fallback): mode, q_ev, acceleration."""
    from problems.manipulator.hybrid_model import applied_acceleration, stage_mode
    from problems.manipulator.study.export import reference_parts
    from toolbox.solution import Status

    ref = reference_parts(robot, cfg, q, qd, q_f, S0, S1, SR)
    params = dict(params, q_now=np.asarray(q), E=ref["E"], H=ref["H"])
    x0 = np.concatenate([np.clip(q, robot.q_lower, robot.q_upper),
                         np.clip(qd, -robot.v_max, robot.v_max)])
    sol = py.mpc.solve(x0, params, previous=prev)
    recovered = sol.status is Status.INFEASIBLE
    if recovered:
        sol = py.recovery.solve(x0, params, previous=prev)
    if sol.status is Status.OPTIMAL:
        u = applied_acceleration(sol.variables, params["u_nom"], params["u_dodge"])
        return stage_mode(sol.variables), ref["q_ev"], u, recovered
    u, ok = ref["evasive"]
    return ("evasive" if ok else "brake", ref["q_ev"], u if ok else ref["brake"], recovered)


def test_docs_cpp_step_runs_on_recorded_steps(manipulator_export, tmp_path):
    """The C++ control step of docs/export.md (rows, q_ev, step, recovery, evasive QP,
    braking) gives the Python controller's q_ev and acceleration on recorded steps
    (recovery steps included) and, at a joint limit, ends in the evasive QP and in
    braking as the Python controller does."""
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.controllers import HybridController

    robot, _, rec, out, _ = manipulator_export
    exe = _docs_program(out, tmp_path)
    py, cfg = HybridController(robot), ControllerConfig()
    seen, recovered = set(), 0
    picks = [(k, None) for k in range(0, len(rec.step), 6)]
    picks += [(100, (0.05, 1.0)), (100, (0.0, 1.0))]      # joint 0 at its upper limit
    for k, at_limit in picks:
        x0, params, prev = rec.step[k]
        q, qd, q_f, S0, S1, SR = (np.array(a, float) for a in rec.dodge[k])
        assert np.allclose(params["q_now"], q) and np.allclose(x0[4:], qd)
        if at_limit is not None:
            q[0], qd[0] = robot.q_upper[0] - at_limit[0], at_limit[1]
        mode, q_ev, a = _run_docs_program(exe, q, qd, q_f, S0, S1, SR, prev,
                                          params["u_nom"], params["u_dodge"])
        mode_py, q_ev_py, a_py, rec_py = _python_chain(py, robot, cfg, q, qd, q_f, S0, S1,
                                                       SR, params, prev)
        recovered += rec_py and mode_py in ("nominal", "soft", "hard")
        assert mode == mode_py, (k, mode, mode_py)
        np.testing.assert_allclose(q_ev, q_ev_py, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a, a_py, rtol=0, atol=1e-8)
        seen.add(mode)
    assert {"nominal", "evasive", "brake"} <= seen, seen
    assert recovered > 0 or not rec.recovery


# ---- terminal auxiliaries (HybridSystem.auxiliary(..., terminal=True)) in the export ----

def _boosted_integrator_with_terminal_bound():
    """x+ = x + u + 0.5 d (|u| <= 1, d a costly boost), terminal w >= |x_N|, w <= 0.5:
    the terminal auxiliary decides whether the boost is needed."""
    from toolbox.hybrid import Cost, HybridSystem

    s = HybridSystem("terminal_export")
    x = s.state("x", 1, lb=-10, ub=10)
    u = s.input("u", 1, lb=-1, ub=1)
    d = s.binary("d")
    s.set_dynamics(x, x + u - 0.5 * d)
    w = s.auxiliary("w", 1, lb=0, ub=10, terminal=True)
    s.constraint(w - x, lb=0, terminal=True)
    s.constraint(w + x, lb=0, terminal=True)
    s.constraint(w, ub=0.5, terminal=True)
    return HybridMPC(s, Cost().track(u, 1.0).track(d, 0.3).terminal_track(w, 1e-3),
                     3, backend="daqp")


def test_terminal_auxiliary_exported_matches_python(tmp_path):
    # x0 = 4 needs the boost (3 unit steps reach only 1 > 0.5); |x0| > 5 is infeasible:
    # the check program must agree with Python on both, and the loaded library must
    # give the boost in the first stage where Python does
    src = build_tools_or_skip()
    mpc = _boosted_integrator_with_terminal_bound()
    states = np.linspace(-6.0, 6.0, 49).reshape(-1, 1)
    export.generate(mpc, tmp_path, "term", daqp_source_path=src, test_states=states)
    log = export.build(tmp_path, check=True)
    found = re.search(r"matched (\d+) of (\d+)", log)
    assert found and found.group(1) == found.group(2) == str(len(states)), log
    ctrl = export.load(tmp_path)
    sol = mpc.solve([4.0])
    assert sol.ok and np.asarray(sol.modes).sum() >= 1   # the boost is used
    u, modes, cost = ctrl.step([4.0])
    assert ctrl.status == 0 and _same(u, modes, cost, mpc.first_input(sol),
                                      np.asarray(sol.modes), sol.cost)
    # by hand: boosting at all 3 stages and u = -2/3 each to x_3 = 0.5 costs
    # 3 (2/3)^2 + 0.9 + 1e-3 0.25 = 2.2335833; 2 boosts cost 2.6836, 1 boost 3.3003
    assert cost == pytest.approx(4 / 3 + 0.9 + 2.5e-4, abs=1e-7)
    np.testing.assert_allclose(u, [-2 / 3, 1.0], atol=1e-7)   # (u, d) of stage 0
    assert mpc.solve([4.9]).ok and not mpc.solve([5.1]).ok
    ctrl.reset()
    ctrl.step([5.1])
    assert ctrl.status != 0


def test_manipulator_braking_terminal_step_exported_matches_python():
    # the manipulator's MIQP with the braking terminal row (stage-wise rows, terminal
    # w and tau) as C, on 4 s of recorded steps of repeated_reach, feasible and not
    import fcntl

    from problems.manipulator import ControllerConfig
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run
    from robots import load_robot
    from robots.human import load_scenario
    from toolbox.export.daqp_source import cache_dir

    src = build_tools_or_skip()
    robot, cfg = load_robot("yumi_left"), ControllerConfig(braking_terminal=True)
    rec, _ = record_run(robot, load_scenario("repeated_reach"), cfg, t_max=4.0)
    mpc = HybridController(robot, cfg).mpc
    statuses = {mpc.solve(x0, p, previous=prev).ok for x0, p, prev in rec.step}
    assert statuses == {True, False}, "the recording should hold both kinds of step"
    out = cache_dir() / "tests" / "manipulator-braking-step-v1"
    out.mkdir(parents=True, exist_ok=True)
    with open(out.parent / "manipulator-braking-step.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        export.generate(mpc, out, "brk", daqp_source_path=src, params=rec.step[0][1],
                        test_cases=rec.step)
        export.build(out)
        t = export.check_times(out, "brk")
    assert t.matched == t.total == len(rec.step)


def test_manipulator_export_refuses_per_stage_rows(tmp_path):
    from problems.manipulator import ControllerConfig
    from problems.manipulator.study.export import export_manipulator

    for option in ("stagewise_swept", "braking_terminal", "braking_first"):
        with pytest.raises(export.ExportError, match=f"{option}=True is not exported"):
            export_manipulator(tmp_path, cfg=ControllerConfig(**{option: True}))


def test_daqp_download_builds_only_daqp_from_source_and_fails_once(tmp_path, monkeypatch):
    """``--no-binary :all:`` made pip build Cython from source for the sdist's metadata,
    past the 300 s time-out on a fresh machine, once per test that asked: the command
    asks only DAQP as source, and a failed download is reported again without a retry."""
    import importlib
    import subprocess

    module = importlib.import_module("toolbox.export.daqp_source")

    calls = []

    def failing_run(cmd, **kwargs):
        calls.append(cmd)
        return subprocess.CompletedProcess(cmd, 1, "", "no network")

    monkeypatch.setenv("HMPC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(module.subprocess, "run", failing_run)
    monkeypatch.setattr(module, "_FAILED_DOWNLOADS", {})
    for _ in range(3):
        with pytest.raises(export.ExportError, match="no network"):
            export.daqp_source()
    assert len(calls) == 1
    cmd = calls[0]
    assert cmd[cmd.index("--no-binary") + 1] == "daqp"
    assert ":all:" not in cmd
