"""Monte Carlo sweeps on dask: 200 runs without contact, kill and resume, the report."""

import contextlib
import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from problems.manipulator.study.records import deterministic_bytes, read_records, record_name
from problems.manipulator.study.sweep import sweep_command, sweep_task
from problems.manipulator.study.sweep_report import aggregate

ROOT = Path(__file__).resolve().parents[1]
# the reduced horizon of the random scenarios: 12 s scripts, episodes that open 0.5 s before
# the first reach into the workspace and last 2.5 s (the reach, the hold, the retreat)
SHORT = ["--episode", "reach", "--duration", "12", "--t-max", "2.5"]
SHORT_SETTINGS = {"seed": 0, "duration": 12.0, "episode": "reach", "faults": {}, "Ts": 0.05,
                  "robots": ["yumi_left"], "cfg": {}, "t_max": 2.5}


def _records(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (out / "records").glob("*.json")}


def test_the_short_episodes_are_dangerous_without_avoidance():
    """The nominal trajectory touches the person in some of them: the 200-run test below
    is not vacuous."""
    recs = [sweep_task(SHORT_SETTINGS, i, ["nominal"])[0] for i in range(6)]
    assert sum(r["contacts"] > 0 for r in recs) >= 2
    assert all(r["time_below_sp_s"] > 0 for r in recs)


def test_200_run_sweep_has_no_contact_for_the_hybrid(tmp_path):
    out = tmp_path / "sweep"
    code = sweep_command(["manipulator", "--runs", "200", "--controllers", "hybrid",
                          "--seed", "0", "--out", str(out), "--workers", "2", "--quiet",
                          *SHORT])
    assert code == 0
    recs = read_records(out)
    assert sorted(r["run"] for r in recs) == list(range(200))
    for r in recs:
        assert r["controller"] == "hybrid" and r["seed"] == r["run"]
        assert r["steps"] == 50 and r["scenario_params"]["episode"] == "reach"
        assert r["scenario_params"]["seed"] == r["run"]
        for key in ("task_time_s", "completed", "mode_fraction", "min_distance_m",
                    "contacts", "time_below_sp_s", "solve_time_ms", "step_time_ms",
                    "fallbacks", "backend", "robot", "scenario", "faults"):
            assert key in r, key
    assert sum(r["contacts"] for r in recs) == 0
    assert min(r["min_distance_m"] for r in recs) > 0.0
    report = json.loads((out / "report.json").read_text())
    assert report["controllers"]["hybrid"]["runs"] == 200
    assert report["controllers"]["hybrid"]["runs_with_contact"] == 0
    fallbacks = report["controllers"]["hybrid"]["fallbacks"]
    assert fallbacks["total"] > 0
    assert sum(fallbacks["kinds"].values()) == fallbacks["total"] == sum(
        r["fallbacks"] for r in recs)
    assert fallbacks["kinds"] == {k: sum(r["fallback_kinds"].get(k, 0) for r in recs)
                                  for k in fallbacks["kinds"]}
    for fig in ("min_distance.png", "step_time_p99.png"):
        assert (out / fig).stat().st_size > 0
    assert "| hybrid | 200 | 0 (0) |" in (out / "report.md").read_text()


def test_fallback_kinds_of_older_records_count_as_unknown():
    """Records written before metrics.json had ``fallback_kinds`` (a resumed sweep can
    mix them): their fallbacks count as ``unknown``, so the kinds still sum to the
    total."""
    from problems.manipulator.study.sweep_report import _fallback_kinds

    recs = [{"fallbacks": 3, "fallback_kinds": {"recovery": 2, "braking": 1}},
            {"fallbacks": 4}, {"fallbacks": 0}, {"fallbacks": 1, "fallback_kinds":
                                                 {"recovery": 1}}]
    assert _fallback_kinds(recs) == {"braking": 1, "recovery": 3, "unknown": 4}


def test_killed_sweep_resumes_without_losing_or_redoing_runs(tmp_path, capsys):
    out = tmp_path / "sweep"
    runs, ctrls = 14, ["hybrid", "one_step"]
    args = ["manipulator", "--runs", str(runs), "--controllers", ",".join(ctrls),
            "--seed", "5", "--out", str(out), "--workers", "2", "--quiet",
            "--episode", "reach", "--duration", "12", "--t-max", "1.5"]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH",
                                                                            "")}
    proc = subprocess.Popen([sys.executable, "-m", "problems.manipulator.study.sweep", *args],
                            cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while len(list((out / "records").glob("*.json"))) < 4:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "no records after 240 s"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)       # the sweep and its dask workers
        proc.wait()
    before = _records(out)
    assert 4 <= len(before) < runs * len(ctrls)
    # a record torn by some other writer is redone, not trusted
    torn = sorted(before)[0]
    (out / "records" / torn).write_text('{"run": 0, "contac')
    torn_before = before.pop(torn)
    mtimes = {n: (out / "records" / n).stat().st_mtime_ns for n in before}

    assert sweep_command(args) == 0
    after = _records(out)
    expected = {record_name(i, c) for i in range(runs) for c in ctrls}
    assert set(after) == expected                              # none lost
    for name, data in before.items():                          # none redone
        assert after[name] == data
        assert (out / "records" / name).stat().st_mtime_ns == mtimes[name]
    assert deterministic_bytes(after[torn]) == deterministic_bytes(torn_before)
    # resumed (and computed by the dask workers) equals fresh (computed here), byte for
    # byte apart from the timing fields
    settings = json.loads((out / "sweep.json").read_text())
    for i in range(runs):
        for rec in sweep_task(settings, i, ctrls):
            name = record_name(i, rec["controller"])
            assert deterministic_bytes(after[name]) == deterministic_bytes(json.dumps(rec)), name
    recs = read_records(out)
    assert len(recs) == len({(r["run"], r["controller"]) for r in recs}) == runs * len(ctrls)
    for r in recs:
        assert record_name(r["run"], r["controller"]) in expected
    assert not list((out / "records").glob(".*.tmp"))
    # a third start has nothing left to do; other settings in the same folder are refused
    assert sweep_command(args) == 0
    assert _records(out) == after
    capsys.readouterr()
    assert sweep_command([*args[:-1], "2.0"]) == 2
    assert "t_max differ" in capsys.readouterr().err
    assert _records(out) == after


def test_fewer_runs_than_the_folder_holds_is_refused(tmp_path, capsys):
    """``--runs 4`` on an 8-run sweep would report half of it without a word."""
    out = tmp_path / "s"
    args = ["manipulator", "--out", str(out), "--controllers", "ssm", *SHORT]
    from problems.manipulator.study.sweep import _check_manifest, _parser, settings_from_args

    _check_manifest(out, settings_from_args(_parser().parse_args([*args, "--runs", "8"])))
    assert sweep_command([*args, "--runs", "4"]) == 2
    assert re.search(r"holds a sweep of 8 runs; --runs 4 would report only part of it",
                     capsys.readouterr().err)


def test_report_ratio_and_fraction_faster():
    def rec(run, ctrl, t, done=True):
        return {"run": run, "controller": ctrl, "completed": done, "task_time_s": t,
                "contacts": 0, "min_distance_m": 0.2, "time_below_sp_s": 0.0, "fallbacks": 0,
                "step_time_ms": {"p99": 1.0}, "faults": {}}
    recs = [rec(0, "hybrid", 9.0), rec(0, "scaling", 10.0), rec(0, "one_step", 9.0),
            rec(1, "hybrid", 12.0), rec(1, "scaling", 10.0), rec(1, "one_step", 15.0),
            rec(2, "hybrid", 8.0), rec(2, "scaling", 10.0), rec(2, "one_step", None, False),
            rec(3, "hybrid", 8.0), rec(3, "scaling", None, done=False),
            rec(3, "one_step", 4.0)]
    ratios = aggregate(recs)["task_time_ratios"]
    r = ratios["hybrid/scaling"]
    assert r["both_completed"] == 3 and r["only_hybrid_completed"] == 1
    assert r["hybrid_faster_fraction"] == pytest.approx(2 / 3)
    assert r["ratio"]["p50"] == pytest.approx(0.9)
    assert r["per_run"] == {"0": 0.9, "1": 1.2, "2": 0.8}
    r = ratios["hybrid/one_step"]
    assert r["per_run"] == {"0": 1.0, "1": 0.8, "3": 2.0}
    assert r["hybrid_faster_fraction"] == pytest.approx(1 / 3)
    assert r["hybrid_not_slower_fraction"] == pytest.approx(2 / 3)
    assert r["only_hybrid_completed"] == 1 and r["only_reference_completed"] == 0


@pytest.mark.parametrize("extra, match", [
    (["--runs", "0"], "--runs must be >= 1"),
    (["--runs", "2", "--controllers", "hybrid,mpc"], r"unknown controller\(s\) \['mpc'\]"),
    (["--runs", "2", "--fault", "gremlins=1"], "unknown fault 'gremlins'"),
    (["--runs", "2", "--fault", "solver_failure=often"], "needs a number, got 'often'"),
    (["--runs", "2", "--fault", "measurement_nan=2"], r"fraction of the steps .* \[0, 1\]"),
    (["--runs", "2", "--fault", "speed=0"], "playback factor"),
    (["--runs", "2", "--robot", "yumi_right"], "no robot named 'yumi_right'"),
    (["--runs", "2", "--set", "w_q=[1, 2]"], "w_q must be one number"),
    (["--runs", "2", "--workers", "0"], "--workers must be >= 1"),
    (["--runs", "2", "--t-max", "nan"], r"--t-max must be a number of seconds > 0, got nan"),
    (["--runs", "2", "--t-max", "-1"], r"--t-max must be a number of seconds > 0"),
    (["--runs", "2", "--duration", "0"], r"--duration must be a number of seconds > 0"),
    (["--runs", "2", "--seed", "-5"], r"--seed must be a whole number >= 0, got -5"),
    (["--runs", "2", "--host", "127.0.0.1:8786"], r"--host takes an address"),
    (["--runs", "2", "--scheduler", "tcp://127.0.0.1:1"],
     r"cannot reach the dask scheduler at tcp://127.0.0.1:1: .*leave --scheduler out"),
    (["--runs", "2", "--scheduler", "somewhere"], r"is not a dask scheduler address"),
    (["--report-only", "--runs", "1"], "no records folder"),
])
def test_bad_sweep_options_are_clear_errors(tmp_path, capsys, extra, match):
    code = sweep_command(["manipulator", "--out", str(tmp_path / "s"), *extra])
    assert code == 2
    assert re.search(match, capsys.readouterr().err)


def test_the_sweep_command_is_registered_as_an_entry_point():
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    target = meta["project"]["entry-points"]["hmpc.commands"]["sweep"]
    assert target == "problems.manipulator.study.sweep:sweep_command"


def test_the_sweeps_cluster_runs_with_coarser_monitoring():
    """The LocalCluster a sweep starts runs with SWEEP_DASK_CONFIG: its scheduler's and
    worker's periodic callbacks at those intervals (1 s tick and memory monitor, 5 s
    system monitor, no profiler), the worker process holding the settings, and this
    process's dask settings left as they were.  Sabotage: the cluster started outside
    ``dask.config.set`` (the worker ticks every 20 ms; fails, seen)."""
    import dask
    import distributed  # noqa: F401 - its defaults enter dask's config on import

    from problems.manipulator.study.sweep import SWEEP_DASK_CONFIG, _client

    def intervals(server) -> dict:
        return {k: pc.callback_time for k, pc in server.periodic_callbacks.items()}

    before = {k: dask.config.get(k) for k in SWEEP_DASK_CONFIG}
    client, cluster = _client(None, 1)
    try:
        keys = list(SWEEP_DASK_CONFIG)
        held = client.run(lambda: [dask.config.get(k) for k in keys])
        worker = client.run(lambda dask_worker: intervals(dask_worker))
        scheduler = client.run_on_scheduler(lambda dask_scheduler: intervals(dask_scheduler))
    finally:
        client.close()
        cluster.close()
    assert list(held.values()) == [list(SWEEP_DASK_CONFIG.values())]
    (worker,) = worker.values()
    assert "profile" not in worker
    assert (worker["tick"], worker["memory_monitor"], worker["monitor"]) == (1000, 1000, 5000)
    assert (scheduler["tick"], scheduler["monitor"]) == (1000, 5000)
    assert {k: dask.config.get(k) for k in SWEEP_DASK_CONFIG} == before


def test_sweep_on_an_existing_scheduler(tmp_path):
    from distributed import LocalCluster

    levels = {n: logging.getLogger(n).level for n in ("problems", "toolbox")}
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        code = sweep_command(["manipulator", "--runs", "2", "--controllers", "one_step,ssm",
                              "--scheduler", cluster.scheduler_address, "--out",
                              str(tmp_path / "s"), "--quiet", "--episode", "reach",
                              "--duration", "12", "--t-max", "0.5"])
    assert code == 0
    assert sorted(_records(tmp_path / "s")) == [record_name(i, c) for i in range(2)
                                                for c in ("one_step", "ssm")]
    # the worker ran its tasks in threads of this process: the loggers are ours again
    assert {n: logging.getLogger(n).level for n in levels} == levels


def test_overlapping_tasks_give_the_loggers_back():
    # task A starts, task B starts, A ends, B ends (threads of one worker): quiet while
    # either runs, the caller's levels after both (a save/restore per task left them at
    # ERROR: B saved A's ERROR and restored it last)
    import threading

    from problems.manipulator.study.output import quiet_loggers

    names = ("problems", "toolbox")
    before = {n: logging.getLogger(n).level for n in names}
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen = []

    def task_a():
        with quiet_loggers(*names):
            a_in.set()
            b_in.wait(5)
        a_out.set()

    def task_b():
        a_in.wait(5)
        with quiet_loggers(*names):
            b_in.set()
            a_out.wait(5)
            seen.append({n: logging.getLogger(n).level for n in names})

    threads = [threading.Thread(target=task_a), threading.Thread(target=task_b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert seen == [{n: logging.ERROR for n in names}]
    assert {n: logging.getLogger(n).level for n in names} == before


def test_tasks_in_threads_of_one_worker_run_one_at_a_time(monkeypatch):
    # two threads of one worker (a LocalCluster(processes=False) has two): the tasks share
    # the process's robot models, whose compiled kinematics are not thread-safe (a
    # segmentation fault in the suite), so they must not overlap.  Sabotage: drop the
    # lock from sweep_task and two tasks are inside at once.
    import threading
    import time

    from problems.manipulator.study import sweep as sweep_module

    inside, most = [0], [0]
    guard = threading.Lock()

    def records(settings, run, controllers):
        with guard:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        time.sleep(0.2)
        with guard:
            inside[0] -= 1
        return [{"run": run}]

    monkeypatch.setattr(sweep_module, "_sweep_records", records)
    out = []
    threads = [threading.Thread(target=lambda i=i: out.append(
        sweep_module.sweep_task({}, i, ["nominal"]))) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert sorted(r[0]["run"] for r in out) == [0, 1, 2]
    assert most[0] == 1


def test_models_shared_between_runs_give_the_records_of_fresh_builds(monkeypatch):
    # a worker builds the hybrid's MIQPs once per set of settings and hands out
    # HybridMPC.fresh copies: runs after others, with the same or other settings in the
    # same process, must give the records of runs on newly built models.  Sabotage: drop
    # the settings from the model's key, and the run with d_min = 0.08 gets the model of
    # d_min = 0.05 (the count of builds fails; seen).
    from problems.manipulator import hybrid_model

    base = {**SHORT_SETTINGS, "t_max": 1.5}
    wider = {**base, "cfg": {"d_min": 0.08}}
    order = [(base, 3), (wider, 3), (base, 4)]   # each leaves the nominal mode
    monkeypatch.setattr(hybrid_model, "_MODELS", {})
    built = []
    real = hybrid_model.manipulator_system
    monkeypatch.setattr(hybrid_model, "manipulator_system",
                        lambda *a, **k: built.append(1) or real(*a, **k))
    shared = [sweep_task(settings, r, ["hybrid"])[0] for settings, r in order]
    assert len(built) == 4        # main and recovery MIQP, once per setting

    monkeypatch.setattr(hybrid_model, "shared_models", contextlib.nullcontext)
    for (settings, r), rec in zip(order, shared, strict=True):
        alone = sweep_task(settings, r, ["hybrid"])[0]
        assert deterministic_bytes(json.dumps(alone)) == \
            deterministic_bytes(json.dumps(rec)), (settings["cfg"], r)
        assert rec["mode_fraction"]["nominal"] < 1.0
    assert len(built) == 4 + 2 * len(order)
    assert shared[0]["min_distance_m"] != shared[1]["min_distance_m"]


def test_quiet_sweep_prints_no_dask_chatter(tmp_path):
    """``--quiet`` keeps the console to our own lines: dask's INFO lines (the scheduler,
    nannies and connections starting and stopping) stay out of it."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH",
                                                                            "")}
    proc = subprocess.run([sys.executable, "-c",       # as `hmpc sweep` (toolbox.cli) runs
                           "import sys; from toolbox.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", "sweep",
                           "manipulator", "--runs", "1", "--controllers", "nominal",
                           "--duration", "3", "--t-max", "0.5", "--workers", "1", "--quiet",
                           "--out", str(tmp_path / "s")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "distributed" not in proc.stderr and "INFO" not in proc.stderr, proc.stderr


def _failing_task(settings, run, controllers):
    raise RuntimeError(f"run {run} broke on purpose")


def test_a_failed_run_is_one_console_line_and_its_traceback_goes_to_a_file(
        tmp_path, capsys, monkeypatch):
    from distributed import LocalCluster

    import problems.manipulator.study.sweep as module

    monkeypatch.setattr(module, "sweep_task", _failing_task)
    out = tmp_path / "s"
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        code = sweep_command(["manipulator", "--runs", "2", "--controllers", "ssm",
                              "--scheduler", cluster.scheduler_address, "--out", str(out),
                              "--quiet", "--duration", "3", "--t-max", "0.5"])
    err = capsys.readouterr().err
    assert code != 0
    lines = [ln for ln in err.splitlines() if "broke on purpose" in ln]
    assert len(lines) == 2 and all("failures.log" in ln for ln in lines), err
    assert "Traceback" not in err
    log = (out / module.FAILURES_LOG).read_text()
    assert log.count("Traceback") == 2 and "_failing_task" in log
