"""The Monte Carlo sweep's speed: per-run wall time with and without the tabulated
person, the 1000-run estimate, and the scaling from 1 to 2 dask workers.

    python benchmarks/sweep_speed.py [--runs 6] [--controller hybrid] [--t-max 30]
                                     [--dask-runs 20] [--skip-dask] [--set NAME=VALUE ...]

``--set`` passes controller settings to both parts, as ``hmpc sweep --set`` does (the
fast path: ``--set backend=cbnb --set compiled=true``).

1. In this process: ``sweep_task`` (the function every dask worker runs) on runs
   0..runs-1 of the default random scenarios (30 s scripts, ``--t-max`` s episodes),
   each run once with the person asked at every step (``run.HUMAN_TABLE = False``, the
   reference) and once with the table (the default), interleaved so that both see the
   same load; the records of the two are compared (identical apart from the timing
   fields).  Prints the median and mean wall time per run and the estimate for 1000
   runs on 2 workers (mean x 1000 / 2, without the fixed start-up).
2. ``hmpc sweep manipulator --runs DASK_RUNS --controllers CONTROLLER`` with
   ``--workers 1`` and ``--workers 2`` (fresh folders), timed from the outside: wall
   time, runs per minute per worker, and the speed-up.  Only meaningful on a quiet
   machine: the load average is printed before and after each part.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def settings(t_max: float, sets: tuple[str, ...] = ()) -> dict:
    """The sweep's settings for the default options (``hmpc sweep`` without flags but
    ``--t-max`` and ``--set``)."""
    from problems.manipulator.study.sweep import _parser, settings_from_args

    args = _parser().parse_args(["manipulator", "--runs", "1", "--out", "unused",
                                 "--t-max", str(t_max),
                                 *[a for s in sets for a in ("--set", s)]])
    return settings_from_args(args)


def per_run(runs: int, controller: str, t_max: float, sets: tuple[str, ...] = ()) -> None:
    from problems.manipulator.study.records import deterministic_bytes
    from problems.manipulator.study.sweep import sweep_task

    run_module = importlib.import_module("problems.manipulator.study.run")
    cfg = settings(t_max, sets)
    sweep_task(cfg, 0, [controller])                     # imports, generated functions
    times: dict[bool, list[float]] = {False: [], True: []}
    same = 0
    for i in range(runs):
        recs = {}
        for use in (False, True):
            run_module.HUMAN_TABLE = use
            t0 = time.perf_counter()
            recs[use] = sweep_task(cfg, i, [controller])
            times[use].append(time.perf_counter() - t0)
        same += all(deterministic_bytes(json.dumps(a)) == deterministic_bytes(json.dumps(b))
                    for a, b in zip(recs[False], recs[True], strict=True))
    run_module.HUMAN_TABLE = True
    for use, label in ((False, "person asked every step (reference)"),
                       (True, "tabulated person (default)")):
        a = np.asarray(times[use])
        print(f"  {label}:".ljust(44) + f"median {np.median(a):.2f} s  mean {a.mean():.2f} s"
              f"  -> 1000 runs on 2 workers ~{a.mean() * 1000 / 2 / 60:.1f} min")
    ratio = np.asarray(times[True]) / np.asarray(times[False])
    print(f"  ratio tabulated / reference: median {np.median(ratio):.2f}; records identical "
          f"apart from timing: {same} of {runs} runs")


def dask_scaling(runs: int, controller: str, t_max: float,
                 sets: tuple[str, ...] = ()) -> None:
    walls = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "problems.manipulator.study.sweep", "manipulator",
                   "--runs", str(runs), "--controllers", controller, "--t-max", str(t_max),
                   "--workers", str(workers), "--out", str(Path(tmp) / "sweep"), "--quiet",
                   *[a for s in sets for a in ("--set", s)]]
            t0 = time.perf_counter()
            done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            walls[workers] = time.perf_counter() - t0
            if done.returncode != 0:
                print(f"  `{' '.join(cmd)}` failed:\n{(done.stdout + done.stderr)[-1500:]}")
                return
        print(f"  --workers {workers}: {walls[workers]:.1f} s for {runs} runs, "
              f"{runs / walls[workers] * 60 / workers:.1f} runs per minute per worker "
              f"(load {os.getloadavg()[0]:.1f})")
    print(f"  speed-up 1 -> 2 workers: {walls[1] / walls[2]:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--controller", default="hybrid")
    ap.add_argument("--t-max", type=float, default=30.0)
    ap.add_argument("--dask-runs", type=int, default=20)
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a controller setting for both parts (repeatable)")
    args = ap.parse_args(argv)
    sets = tuple(args.set)
    print(f"load average before: {os.getloadavg()}")
    if args.runs > 0:                                  # --runs 0: the dask part only
        print(f"sweep_task, {args.controller}, {args.runs} runs of {args.t_max} s "
              f"(in process), settings {list(sets) or 'default'}:")
        per_run(args.runs, args.controller, args.t_max, sets)
        print(f"load average: {os.getloadavg()}")
    if not args.skip_dask:
        print(f"hmpc sweep, {args.dask_runs} runs of {args.controller}:")
        dask_scaling(args.dask_runs, args.controller, args.t_max, sets)
        print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
