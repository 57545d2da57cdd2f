"""Per-step figures of the manipulator controller: the fast path (compiled MIQP data and
presolve, backend ``cbnb``) against main's path (Python data and presolve, backend
``daqp``), measured in the same run, at several horizons.

    python benchmarks/manipulator_step.py [--horizons 5 10 20] [--t-max 90]
                                          [--scenario paper] [--robot yumi_left]
                                          [--compiled true|presolve]
                                          [--compile-up-to 10] [--backends]
                                          [--c-export DIR]

For every horizon N, both paths run the same closed loop (the hybrid controller on the
scenario), and print, main / fast / fast:main ratio:

* the whole control step (kinematics, distances, Ruckig, safety field, MIQP);
* the MIQP in the loop: ``HybridMPC.step`` (parameter vector, data, presolve, solve,
  certificate, inversion) and the registry-timed solve alone (``Solution.solve_time_s``:
  backend and certificate), with the recovery MIQP where the main one is infeasible;
* the nodes per solve (QPs for cbnb; DAQP's nodes for daqp);
* the same MIQPs replayed (recorded from main's loop): registry-timed daqp and cbnb,
  the compiled tree alone (its C call), and whether the optimal costs agree (1e-6
  relative).

The machine's load (``uptime``) is printed before and after.  ``--backends`` adds the
older table: every installed backend on the recorded N = 5 steps.  ``--c-export DIR``
adds the controller on its exported C libraries
(:class:`problems.manipulator.exported.CHybridController`: the MIQP and recovery steps,
safety rows, q_ev and fallbacks in C; Ruckig and the swept volumes in Python), exported
into DIR first when DIR holds no current export (about a minute), at the paper's N = 5:
its whole step and its MIQP step in the loop, against the fast path's of the same run.
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from problems.manipulator import ControllerConfig, HybridController
from problems.manipulator.hybrid_model import manipulator_mpc
from problems.manipulator.study import run
from robots import load_robot
from robots.human import load_scenario
from toolbox.backends import solve
from toolbox.backends.cbnb import Memory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.backend_kinds import miqp_backends  # noqa: E402 (highs: MILPs only)


def stats(ms) -> dict[str, float]:
    a = np.asarray(ms, float)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def fmt(ms) -> str:
    s = stats(ms)
    return (f"median {s['median']:7.3f}  p90 {s['p90']:7.3f}  p99 {s['p99']:7.3f}  "
            f"max {s['max']:7.3f} ms")


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


class TimedHybrid(HybridController):
    """The hybrid controller with ``mpc.step`` timed (both MIQPs) and every step's
    ``(x0, params, previous)`` of the main MIQP recorded."""

    def __init__(self, robot, cfg=None, **mpc_options) -> None:
        super().__init__(robot, cfg, **mpc_options)
        self.mpc_ms: list[float] = []
        self.nodes: list[int] = []
        self.recorded: list[tuple] = []
        self._wrap(self.mpc, record=True)
        self._wrap(self.recovery, record=False)

    def _wrap(self, mpc, record: bool) -> None:
        inner = mpc.step

        def step(x0, params=None, **kw):
            if record:
                prev, _ = mpc.memory
                self.recorded.append((np.array(x0, float), params,
                                   None if prev is None else prev.copy()))
            t0 = time.perf_counter()
            out = inner(x0, params, **kw)
            self.mpc_ms.append((time.perf_counter() - t0) * 1e3)
            self.nodes.append(int(out[1].nodes))
            return out

        mpc.step = step


def closed_loop(robot, scenario, N: int, backend: str, compiled, t_max: float):
    cfg = ControllerConfig(N=N, backend=backend)
    opts = {} if compiled is False else {"compiled": compiled}
    t0 = time.perf_counter()
    holder = {}

    class Ctrl(TimedHybrid):
        def __init__(self, robot, cfg=None, **kw):
            super().__init__(robot, cfg, **kw)
            holder["ctrl"] = self

    metrics, log = run(robot, scenario, Ctrl, cfg, t_max=t_max, controller_options=opts)
    metrics["step_ms"] = list(log.step_ms)
    metrics["solve_ms"] = [s for s in log.solve_ms if s > 0] or [0.0]
    return metrics, holder["ctrl"], time.perf_counter() - t0


def replay(ctrl: TimedHybrid) -> dict[str, tuple[list, list, list]]:
    """The recorded main MIQPs solved with daqp and cbnb (times ms, nodes, costs)."""
    qs = [ctrl.mpc.miqp(x0, p, previous=prev) for x0, p, prev in ctrl.recorded]
    out = {}
    for name, opts in (("daqp", {}), ("cbnb", {"memory": Memory()})):
        times, nodes, costs = [], [], []
        for q in qs:
            sol = solve(q, name, **opts)
            times.append(sol.solve_time_s * 1e3)
            nodes.append(sol.nodes)
            costs.append(sol.cost if sol.ok else np.inf)
        out[name] = (times, nodes, costs)
    out["C tree"] = (c_tree_times(qs), [], [])
    return out


def c_tree_times(qs) -> list[float]:
    """The compiled tree alone on each MIQP (the C call through ctypes: no Python
    validation, answer objects or registry), with the loop's memory, ms."""
    from toolbox.backends.cbnb import _Call

    mem, call, times = Memory(), _Call(), []
    for q in qs:
        call.load(q, None)
        t0 = time.perf_counter()
        call.run(None, None, True, False, mem.pointer)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def agree(a, b) -> int:
    return sum(1 for x, y in zip(a, b, strict=True)
               if (np.isinf(x) and np.isinf(y)) or abs(x - y) <= 1e-6 * max(1.0, abs(y)))


def row(label: str, main, fast, key: str = "median") -> str:
    m, f = stats(main)[key], stats(fast)[key]
    return f"  {label:34s} {key:6s} {m:9.3f} {f:9.3f}   x{f / m:5.2f}"


def _task(metrics: dict) -> str:
    """The task time, or that the run did not complete within its ``t_max``."""
    t = metrics.get("task_time_s")
    return f"{t} s" if t is not None else f"not completed in {metrics['steps']} steps"


def horizon_report(robot, scenario, N: int, compiled, t_max: float) -> None:
    mm, main, t_main = closed_loop(robot, scenario, N, "daqp", False, t_max)
    fm, fast, t_fast = closed_loop(robot, scenario, N, "cbnb", compiled, t_max)
    print(f"\nN = {N}: {mm['steps']} steps (fast path {fm['steps']}), task "
          f"{_task(mm)} / {_task(fm)}, runs took {t_main:.1f} s / "
          f"{t_fast:.1f} s (fast: compiled={compiled!r}, the build included)")
    print(f"  {'':34s} {'':6s} {'main':>9s} {'fast':>9s}   fast:main")
    ms = {"whole step": (mm["step_ms"], fm["step_ms"]),
          "MIQP in the loop (HybridMPC.step)": (main.mpc_ms, fast.mpc_ms),
          "MIQP solve (registry-timed)": (mm["solve_ms"], fm["solve_ms"])}
    for label, (a, b) in ms.items():
        for key in ("median", "p99", "max"):
            print(row(label if key == "median" else "", a, b, key))
    print(row("nodes per solve", main.nodes, fast.nodes) + "   (mean "
          f"{np.mean(main.nodes):.2f} / {np.mean(fast.nodes):.2f})")
    rep = replay(main)
    (td, nd, cd), (tc, nc, cc) = rep["daqp"], rep["cbnb"]
    print(f"  replayed {len(cd)} recorded MIQPs (main's loop), registry-timed:")
    for key in ("median", "p99", "max"):
        print(row("daqp -> cbnb" if key == "median" else "", td, tc, key))
    print(f"  {'nodes per solve':34s} median {np.median(nd):9.0f} {np.median(nc):9.0f}   "
          f"(mean {np.mean(nd):.2f} / {np.mean(nc):.2f}, max {max(nd)} / {max(nc)})")
    for key in ("median", "p99"):
        print(row("daqp -> C tree alone (ctypes call)" if key == "median" else "", td,
                  rep["C tree"][0], key))
    print(f"  optimal costs agree: {agree(cc, cd)}/{len(cd)}")


def c_controller_report(robot, scenario, t_max: float, out: Path) -> None:
    """The controller on its exported C libraries against the fast path, N = 5."""
    from problems.manipulator.exported import CHybridController
    from problems.manipulator.study.export import export_manipulator

    t0 = time.perf_counter()
    export_manipulator(out, robot, ControllerConfig(), scenario=scenario)
    t_export = time.perf_counter() - t0
    fm, fast, _ = closed_loop(robot, scenario, 5, "cbnb", True, t_max)
    timed = {}

    class CTimed(CHybridController):
        def __init__(self, robot, cfg=None, **kw):
            super().__init__(robot, cfg, **kw)
            timed["mpc"] = mpc_ms = []
            inner = self.mpc.step

            def step(x0, params=None, **kw):
                t = time.perf_counter()
                out_ = inner(x0, params, **kw)
                mpc_ms.append((time.perf_counter() - t) * 1e3)
                return out_

            self.mpc.step = step

    cm, log = run(robot, scenario, CTimed, ControllerConfig(), t_max=t_max,
                  controller_options={"export_dir": out})
    print(f"\nN = 5 on the exported C libraries ({out}, export {t_export:.0f} s): "
          f"{cm['steps']} steps, task {_task(cm)} / fast path {_task(fm)}")
    print(f"  {'':34s} {'':6s} {'fast':>9s} {'C':>9s}   C:fast")
    for label, (a, b) in {"whole step": (fm["step_ms"], list(log.step_ms)),
                          "MIQP step in the loop": (fast.mpc_ms, timed["mpc"])}.items():
        for key in ("median", "p99", "max"):
            print(row(label if key == "median" else "", a, b, key))


def backends_table(robot, scenario, t_max: float) -> None:
    """Every installed backend on the recorded N = 5 steps (the older table)."""
    cfg = ControllerConfig()
    _, ctrl, _ = closed_loop(robot, scenario, 5, "daqp", False, t_max)
    print("\nsame recorded MIQPs (N = 5), every backend (registry-timed solve):")
    variants = {"eliminated": HybridController(robot, cfg).mpc,
                "with f": manipulator_mpc(robot.q_lower, robot.q_upper, robot.v_max,
                                          robot.a_max, cfg, eliminate=False)}
    reference = None
    for vname, mpc in variants.items():
        qs = [mpc.miqp(x0, p, previous=prev) for x0, p, prev in ctrl.recorded]
        print(f"  MIQP {vname}: {qs[0].n} variables, {qs[0].binary.size} binaries, "
              f"median {int(np.median([q.m for q in qs]))} rows")
        for b in miqp_backends():
            sub = range(0, len(qs), 10 if b in ("bonmin", "gurobi") else 1)
            times, costs, nodes = [], {}, []
            for i in sub:
                sol = solve(qs[i], b)
                times.append(sol.solve_time_s * 1e3)
                nodes.append(sol.nodes)
                costs[i] = sol.cost if sol.ok else np.inf
            if reference is None:
                reference = costs
            same = agree([costs[i] for i in costs], [reference[i] for i in costs])
            print(f"    {b:12s} {fmt(times)}  nodes median {np.median(nodes):5.0f}  "
                  f"agree with daqp (eliminated) {same}/{len(costs)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--robot", default="yumi_left")
    ap.add_argument("--t-max", type=float, default=90.0)
    ap.add_argument("--horizons", type=int, nargs="+", default=[5, 10, 20])
    ap.add_argument("--compiled", choices=("true", "presolve"), default="true",
                    help="the fast path's data function compiled too, or only the presolve")
    ap.add_argument("--compile-up-to", type=int, default=10, metavar="N",
                    help="beyond this horizon the fast path compiles only the presolve "
                         "(gcc takes minutes on the data function: about 3 min at N = 10 "
                         "on the loaded 2-core machine, once per machine)")
    ap.add_argument("--backends", action="store_true",
                    help="also every installed backend on the recorded N = 5 steps")
    ap.add_argument("--c-export", type=Path, metavar="DIR",
                    help="also the controller on its exported C libraries (exported "
                         "into DIR when needed)")
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    robot, scenario = load_robot(args.robot), load_scenario(args.scenario)
    compiled = True if args.compiled == "true" else "presolve"
    print(f"{args.robot} on {args.scenario}; main: daqp, Python data and presolve; fast: "
          f"cbnb, compiled={compiled!r}")
    print("load before:", uptime())
    for N in args.horizons:
        horizon_report(robot, scenario, N, compiled if N <= args.compile_up_to
                       else "presolve", args.t_max)
    if args.backends:
        backends_table(robot, scenario, args.t_max)
    if args.c_export is not None:
        c_controller_report(robot, scenario, args.t_max, args.c_export)
    print("\nload after:", uptime())


if __name__ == "__main__":
    main()
