"""Monte Carlo sweeps of the manipulator controllers on dask.distributed.

    hmpc sweep manipulator --runs N --controllers hybrid,scaling,one_step --seed S --out DIR
        [--scheduler ADDRESS] [--workers K] [--robot NAME[,NAME...]]
        [--t-max 45] [--duration 30] [--episode full|reach] [--fault NAME[=VALUE] ...]
        [--set NAME=VALUE ...] [--host 127.0.0.1] [--report-only] [--quiet]

Run ``i`` uses the random human of seed ``S + i`` (:func:`robots.human.random_scenario`)
and, when several robots are given, a robot drawn from that seed; every controller of the
sweep runs on the same scenario and robot.  One task per (run, controller) goes to the
cluster: a :class:`distributed.LocalCluster` of ``--workers`` processes on this machine
(default: one per core), or the scheduler at ``--scheduler``.  The client writes each
result, as it arrives, to ``DIR/records/<run>_<controller>.json`` through a temporary
file and ``os.replace``, so a record is either complete or absent.  Started again on the
same DIR, a sweep skips every record that exists and parses and computes only the rest:
an interrupted sweep loses at most the runs in flight.  ``DIR/sweep.json`` holds the
settings; resuming with different settings (other than a larger ``--runs``) is refused.

Records are deterministic: the controllers' MIQPs get a budget of branch-and-bound nodes
(``ControllerConfig.node_budget``), not of wall-clock time, so a record depends on the
settings only, never on the machine or its load; only its timing fields
(:data:`.records.TIMING_FIELDS`) do.  A resumed sweep's records equal a fresh one's.

The LocalCluster (scheduler, workers, dashboard) listens on 127.0.0.1 only; ``--host``
exposes it on another address, with a warning.

The scenario lasts at least the run (``--duration`` is raised to ``--t-max``, times the
speed factor): beyond its duration a script is not checked against its bounds.

Episodes: ``full`` runs the scenario from t = 0; ``reach`` starts it ``LEAD_S`` before the
person's first reach into the workspace, so a short ``--t-max`` (3 s) still holds the
dangerous part (the reduced horizon of the test suite).

Faults (``--fault``, repeatable): ``solver_failure=P``, ``solver_timeout=P``,
``measurement_nan=P``, ``measurement_missing=P`` (fractions of steps), ``burst=K``
(measurement faults in bursts of K steps), ``occlusion`` (the hand is hidden during the
first reach and appears at its target), ``speed=F`` (the person plays F times faster than
the bounds assume), ``max_hold=S`` (s).  Every sweep runs the controllers behind the
fault guard (:mod:`problems.manipulator.study.faults`), faults or not.

At the end (or alone with ``--report-only``) the aggregate report is written:
``DIR/report.json``, ``DIR/report.md`` and figures (:mod:`.sweep_report`).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from toolbox.errors import HybridError, ModelError

from ..controllers import check_controller_names
from . import output
from .options import LOOPBACK, check_host, controller_config, parse_settings, robot_help
from .output import quiet_loggers
from .records import is_record, record_name, write_atomic

__all__ = ["SETTINGS_VERSION", "sweep", "sweep_command", "sweep_task", "scenario_for_run",
           "settings_from_args"]

SETTINGS_VERSION = 3     # 3: node budgets (deterministic records), the contact audit
FAILURES_LOG = "failures.log"   # a failed task's traceback, in the sweep folder
LEAD_S = 0.5            # a reach episode starts this long before the first reach, s
_FAULT_RATES = ("solver_failure", "solver_timeout", "measurement_nan", "measurement_missing")
#: dask's monitoring in the LocalCluster a sweep starts, coarser than dask's defaults:
#: the workers' statistical profiler (a stack sample every 10 ms), the event loops' tick
#: (20 ms), the workers' memory monitor (100 ms) and the system monitor (500 ms) each
#: interrupt the single task thread of a worker on its core.  With these, 100 runs take
#: about 9 % less wall time on the 2-core machine (docs/benchmarks.md, "Dask's monitoring");
#: a worker still pauses, spills or restarts on its memory limits, within 1 s.  A cluster
#: given with ``--scheduler`` keeps its own settings (docs/safety.md has the same ones as
#: environment variables for ``dask worker``).
SWEEP_DASK_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


# ------------------------------------------------------------------------- one run

def _first_reach(spec: dict) -> tuple[float, float] | None:
    """Scenario times (s) when the first reach starts and when its hand is at the target."""
    best = None
    for frames in spec.get("arms", {}).values():
        for a, b in zip(frames, frames[1:], strict=False):
            if "rest" in a and "target" in b and (best is None or a["time"] < best[0]):
                best = (float(a["time"]), float(b["time"]))
    return best


def scenario_for_run(settings: dict, run: int):
    """The scenario of run ``run`` (episode start applied), its parameters, and the
    occlusion window (run time, s) when the sweep asks for one."""
    from robots.human import random_scenario
    from robots.human.warp import warp

    seed = settings["seed"] + run
    speed = float(settings["faults"].get("speed", 1.0))
    # the script is validated against its bounds up to its duration only: make it last
    # the whole run (the person keeps visiting), and generate again if the episode start
    # pushes the end further (a longer script may need stretching, which moves the start)
    duration = max(settings["duration"], speed * settings["t_max"])
    for _ in range(5):
        base = random_scenario(seed, duration=duration)
        reach = _first_reach(base.spec)
        start = 0.0
        if settings["episode"] == "reach" and reach is not None:
            start = max(0.0, reach[0] - LEAD_S)
        if start + speed * settings["t_max"] <= base.duration + 1e-9:
            break
        duration = start + speed * settings["t_max"] + 1.0
    else:
        raise ModelError(f"run {run}: no scenario of seed {seed} lasts the episode; give a "
                         "longer --duration")
    occlusion = None
    if settings["faults"].get("occlusion") and reach is not None:
        t0 = max(0.0, (reach[0] - start) / speed)
        occlusion = (t0, max((reach[1] - start) / speed - t0, settings["Ts"]))
    params = {"seed": seed, "name": base.name, "duration_s": base.duration,
              "episode": settings["episode"], "start_s": start, "speed_factor": speed,
              "first_reach_s": list(reach) if reach else None,
              "bounds": dict(base.spec["bounds"]),
              "visits": len(base.spec.get("torso", [])) // 4,
              "reaches": sum(sum(1 for f in fr if "target" in f) // 2
                             for fr in base.spec.get("arms", {}).values())}
    return warp(base, start=start), params, occlusion


def _robot_for_run(settings: dict, run: int) -> str:
    robots = settings["robots"]
    if len(robots) == 1:
        return robots[0]
    rng = np.random.default_rng([settings["seed"] + run, 7])
    return robots[int(rng.integers(len(robots)))]


_ROBOTS: dict[str, object] = {}


def _robot(name: str):
    if name not in _ROBOTS:                 # one load per worker process, reused
        from robots import load_robot

        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


def sweep_task(settings: dict, run: int, controllers: list[str]) -> list[dict]:
    """Run ``run`` of a sweep with each of ``controllers``: the records for ``DIR/records``.

    Each record has the keys of metrics.json, plus ``run``, ``seed``, ``scenario_params``,
    ``fault_spec`` and ``robot_choice``.  Runs on a worker (one scenario built for all the
    controllers); deterministic for given settings.  Tasks in threads of one process
    run one after the other (:data:`.output.RUN_LOCK`): give a dask worker more
    processes, not more threads (``dask worker ADDRESS --nworkers K --nthreads 1``).
    """
    from ..hybrid_model import shared_models

    # one run at a time per process; the hybrid's MIQPs built once per worker
    with output.RUN_LOCK, quiet_loggers("problems", "toolbox"), shared_models():
        return _sweep_records(settings, run, controllers)


def _sweep_records(settings: dict, run: int, controllers: list[str]) -> list[dict]:
    from ..config import ControllerConfig
    from .faults import FaultSpec
    from .run import run as run_once

    scenario, params, occlusion = scenario_for_run(settings, run)
    robot_name = _robot_for_run(settings, run)
    cfg = ControllerConfig(**settings["cfg"])
    f = settings["faults"]
    spec = FaultSpec(seed=params["seed"], occlusion=occlusion, speed=params["speed_factor"],
                     burst=int(f.get("burst", 1)), max_hold_s=float(f.get("max_hold", 0.5)),
                     **{k: float(f.get(k, 0.0)) for k in _FAULT_RATES})
    out = []
    for controller in controllers:
        metrics, _ = run_once(_robot(robot_name), scenario, controller, cfg,
                              t_max=settings["t_max"], faults=spec)
        out.append({**metrics, "run": run, "seed": params["seed"], "robot_choice": robot_name,
                    "scenario_params": params, "fault_spec": spec.to_dict()})
    return out


# ------------------------------------------------------------------------- manifest

def _check_manifest(out: Path, settings: dict) -> None:
    path = out / "sweep.json"
    fixed = {k: v for k, v in settings.items() if k != "runs"}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if isinstance(old, dict):
            old_fixed = {k: v for k, v in old.items() if k != "runs"}
            if old_fixed != fixed:
                diff = sorted(k for k in set(old_fixed) | set(fixed)
                              if old_fixed.get(k) != fixed.get(k))
                raise ModelError(
                    f"{out} holds a sweep with other settings ({', '.join(diff)} differ: "
                    f"{ {k: old_fixed.get(k) for k in diff} }); resume it with the same "
                    "options, or give a new --out")
            runs = old.get("runs")
            if isinstance(runs, int) and settings["runs"] < runs:
                raise ModelError(
                    f"{out} holds a sweep of {runs} runs; --runs {settings['runs']} would "
                    f"report only part of it: give --runs {runs} (or more, to extend it), "
                    "or a new --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(settings, indent=2))
    except OSError as err:
        raise ModelError(f"cannot write the sweep folder {out}: {err.strerror or err}; give "
                         "an --out folder you can write to") from None


# ------------------------------------------------------------------------- the sweep

#: seconds to wait for a --scheduler to answer
CONNECT_TIMEOUT_S = 10.0


def check_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """A TCP connection to a dask scheduler's ``[tcp://]host:port``, before any work
    (other schemes are left to dask).

    Raises
    ------
    ModelError
        The address has no port, or nothing answers there within ``timeout`` s.
    """
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        return                  # inproc://, ucx://...: dask's own connection decides
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise ModelError(f"--scheduler {address!r} is not a dask scheduler address; give "
                         "tcp://HOST:PORT (`dask scheduler` prints it)")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as err:
        raise ModelError(f"cannot reach the dask scheduler at {address}: "
                         f"{err.strerror or err}; start it (`dask scheduler`) and its "
                         "workers, or leave --scheduler out for a cluster on this "
                         "machine") from None


def _client(scheduler: str | None, workers: int | None, host: str = LOOPBACK):
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        check_scheduler(scheduler)
        try:
            return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s"), None
        except (OSError, TimeoutError) as err:
            raise ModelError(f"cannot connect to the dask scheduler at {scheduler}: {err}; "
                             "check that it runs, or leave --scheduler out") from None
    n = workers or os.cpu_count() or 1
    # dashboard_address=None does not disable the HTTP server (dask/distributed#8136);
    # a random port keeps several sweeps on one machine from fighting over 8787.  The
    # scheduler, the workers and the dashboard all listen on ``host`` (loopback).
    # (the scheduler reads the settings when it starts, each nanny hands them to its
    # worker process)
    with dask.config.set(SWEEP_DASK_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host=host,
                               # the workers print no ERROR lines either (a failed task
                               # dumps its traceback, heartbeats complain at shutdown): the
                               # loop below reports a failure in one line and in FAILURES_LOG
                               dashboard_address=f"{host}:0", silence_logs=logging.CRITICAL,
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
    return Client(cluster), cluster


def _log_failure(path: Path, key: str, err: BaseException) -> None:
    """Append a failed task's error and traceback to ``path`` (the console gets one
    line; dask's own dump of the traceback is silenced in the workers)."""
    import traceback

    text = "".join(traceback.format_exception(type(err), err, err.__traceback__))
    with open(path, "a", encoding="utf-8") as f:
        f.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%S')} task {key}\n{text}\n")


def sweep(settings: dict, out: Path, scheduler: str | None = None, workers: int | None = None,
          progress: bool = True, host: str = LOOPBACK) -> dict:
    """Run (or resume) a sweep; returns record counts ``{"total", "resumed", "done",
    "failed"}``.

    Parameters
    ----------
    settings : dict
        As built by :func:`settings_from_args` (runs, controllers, seed, robots, t_max,
        duration, episode, faults, cfg, Ts).
    out : pathlib.Path
        Sweep folder; records go to ``out/records``.
    scheduler : str, optional
        Address of a running dask scheduler; default a LocalCluster.
    workers : int, optional
        LocalCluster worker processes (default: the number of cores).
    progress : bool
        Print a progress line on stderr.
    host : str
        Address the LocalCluster listens on (default loopback).
    """
    from distributed import as_completed

    out = Path(out)
    _check_manifest(out, settings)
    rec_dir = out / "records"
    rec_dir.mkdir(exist_ok=True)
    for stale in rec_dir.glob(".*.tmp"):     # a write cut short by a crash
        stale.unlink(missing_ok=True)
    todo, resumed = [], 0           # (run, controllers still missing)
    for i in range(settings["runs"]):
        missing = [c for c in settings["controllers"]
                   if not is_record(rec_dir / record_name(i, c))]
        resumed += len(settings["controllers"]) - len(missing)
        if missing:
            todo.append((i, missing))
    total = settings["runs"] * len(settings["controllers"])
    counts = {"total": total, "resumed": resumed, "done": 0, "failed": 0}
    if not todo:
        return counts
    dask_log = logging.getLogger("distributed")
    dask_level = dask_log.level
    dask_log.setLevel(logging.WARNING)   # its INFO lines (start, stop) are not ours to show
    client, cluster = _client(scheduler, workers, host)
    t0 = time.perf_counter()
    try:
        futures = {client.submit(sweep_task, settings, i, cs, pure=False,
                                 key=f"sweep-{settings['seed']}-{i}-{os.getpid()}"): cs
                   for i, cs in todo}
        for fut in as_completed(futures):
            try:
                recs = fut.result()
            except Exception as err:  # noqa: BLE001 - one bad run must not stop the sweep
                counts["failed"] += len(futures[fut])
                _log_failure(out / FAILURES_LOG, fut.key, err)
                print(f"\nsweep: task {fut.key} failed: {type(err).__name__}: {err} "
                      f"(traceback in {out / FAILURES_LOG})", file=sys.stderr)
                continue
            for rec in recs:
                write_atomic(rec_dir / record_name(rec["run"], rec["controller"]),
                              json.dumps(rec))
                counts["done"] += 1
            if progress:
                _progress(counts, total - resumed, time.perf_counter() - t0)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        dask_log.setLevel(dask_level)
    if progress:
        print(file=sys.stderr)
    return counts


def _progress(counts: dict, todo: int, elapsed: float) -> None:
    n = counts["done"] + counts["failed"]
    rate = n / max(elapsed, 1e-9)
    eta = (todo - n) / rate if rate > 0 else float("nan")
    print(f"\rsweep: {counts['resumed'] + counts['done']}/{counts['total']} records "
          f"({counts['resumed']} resumed, {counts['failed']} failed)  {rate:5.2f} /s  "
          f"eta {eta:6.0f} s", end="", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------- command line

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hmpc sweep", description=__doc__.split("\n")[0])
    p.add_argument("problem", choices=["manipulator"], help="the problem (manipulator)")
    p.add_argument("--runs", type=int, required=True, help="number of random scenarios")
    p.add_argument("--controllers", default="hybrid,scaling,one_step,ssm",
                   help="comma-separated controllers (default hybrid,scaling,one_step,ssm)")
    p.add_argument("--seed", type=int, default=0, help="run i uses the scenario of seed S + i")
    p.add_argument("--out", required=True, help="sweep folder (records, report)")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--robot", default="yumi_left", help=robot_help(several=True))
    p.add_argument("--t-max", type=float, default=45.0, help="simulated time limit per run, s")
    p.add_argument("--duration", type=float, default=30.0, help="scenario length, s")
    p.add_argument("--episode", choices=("full", "reach"), default="full",
                   help="full scenario, or a start just before the first reach")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[=VALUE]",
                   help="inject a fault (see the module help), repeatable")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a controller setting (see ControllerConfig), repeatable")
    p.add_argument("--host", default=LOOPBACK,
                   help="address the LocalCluster (scheduler, workers, dashboard) listens "
                        "on (default 127.0.0.1; another one exposes it, with a warning)")
    p.add_argument("--report-only", action="store_true",
                   help="only (re)write the report from the records in --out")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _faults(items: list[str]) -> dict:
    from .faults import FaultSpec

    known = {*_FAULT_RATES, "burst", "occlusion", "speed", "max_hold"}
    out: dict = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in known:
            raise ModelError(f"unknown fault {name!r}; use one of {sorted(known)}")
        if name == "occlusion":
            if value not in ("", "1", "true", "yes"):
                raise ModelError("--fault occlusion takes no value")
            out[name] = True
            continue
        try:
            out[name] = int(value) if name == "burst" else float(value)
        except ValueError:
            raise ModelError(f"--fault {name}=VALUE needs a number, got {value!r}") from None
    FaultSpec(**{k: v for k, v in out.items() if k not in ("occlusion", "max_hold")},
              max_hold_s=out.get("max_hold", 0.5))      # the same checks as for run()
    return out


def settings_from_args(args) -> dict:
    """Validated sweep settings (the content of ``DIR/sweep.json``) from parsed options."""
    if args.runs < 1:
        raise ModelError(f"--runs must be >= 1, got {args.runs}")
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    for flag, value in (("--t-max", args.t_max), ("--duration", args.duration)):
        if not np.isfinite(value) or value <= 0:
            raise ModelError(f"{flag} must be a number of seconds > 0, got {value}")
    if args.seed < 0:
        raise ModelError(f"--seed must be a whole number >= 0, got {args.seed}")
    controllers = [c for c in args.controllers.split(",") if c]
    check_controller_names(controllers)
    robots = [r for r in args.robot.split(",") if r]
    if not robots:
        raise ModelError("--robot needs at least one robot name or URDF path")
    overrides = parse_settings(args.set)
    cfg = controller_config(overrides)
    return {"version": SETTINGS_VERSION, "runs": args.runs, "controllers": controllers,
            "seed": args.seed, "robots": robots, "t_max": args.t_max,
            "duration": args.duration, "episode": args.episode,
            "faults": _faults(args.fault), "cfg": overrides, "Ts": cfg.Ts}


def _check_robots(robots: list[str]) -> None:
    from robots import load_robot

    for name in robots:          # here, so that a bad name fails before any cluster starts
        _ROBOTS[name] = load_robot(name)


def sweep_command(argv: list[str]) -> int:
    """``hmpc sweep manipulator ...``"""
    from .sweep_report import write_report

    args = _parser().parse_args(argv)
    out = Path(args.out)
    try:
        if args.report_only:
            if not (out / "records").is_dir():
                raise ModelError(f"{out} has no records folder: run the sweep first")
            report = write_report(out)
        else:
            settings = settings_from_args(args)
            check_host(args.host, "the dask cluster", warn=args.scheduler is None)
            if args.scheduler:
                check_scheduler(args.scheduler)
            _check_robots(settings["robots"])
            counts = sweep(settings, out, args.scheduler, args.workers, not args.quiet,
                           args.host)
            print(f"sweep: {counts['done']} records written, {counts['resumed']} already "
                  f"there, {counts['failed']} failed, in {out / 'records'}")
            report = write_report(out)
            if counts["failed"]:
                print("sweep: some runs failed; start the same command again to retry them",
                      file=sys.stderr)
                return 1
    except HybridError as err:
        print(f"hmpc sweep: error: {err}", file=sys.stderr)
        return 2
    print(report["markdown"])
    print(f"wrote {out}/report.json, report.md and figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(sweep_command(sys.argv[1:]))
