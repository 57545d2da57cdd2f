"""Which MIQP a hybrid step solves, with what outcome, nodes and time, at a horizon N.

    python benchmarks/recovery_solves.py [--horizon 20] [--t-max 6] [--scenario paper]
        [--robot yumi_left] [--default-path] [--set NAME=VALUE ...]

Runs the hybrid controller (fast path unless ``--default-path``: cbnb over the compiled
data) and records every ``HybridMPC.step`` of its two problems, the main MIQP and the
recovery MIQP with slacked safety rows (solved when the main one is infeasible), with
its status, the solver's QP (node) count and the wall-clock time of the whole step
(parameter vector, data, solve, inversion).  Prints, per problem and status, the count
and the median and largest nodes and times, and the QP sizes seen.  This is what a
longer horizon costs and why (docs/benchmarks.md, "The Python around the tree").  The
times depend on the machine and its load (printed).
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import time

import numpy as np

from problems.manipulator import ControllerConfig, HybridController
from problems.manipulator.study import run
from problems.manipulator.study.options import parse_settings
from robots import load_robot
from robots.human import load_scenario


def record(mpc, tag: str, out: list, shapes: dict) -> None:
    """Wrap ``mpc.step`` (this instance only) to append ``(tag, status, nodes, s)`` to
    ``out``, and the first numeric MIQP's ``(variables, rows, binaries)`` to ``shapes``
    (formed again outside the timed step)."""
    real = mpc.step

    def step(x0, params=None, **kw):
        t0 = time.perf_counter()
        u, sol = real(x0, params, **kw)
        out.append((tag, sol.status.value, int(sol.nodes), time.perf_counter() - t0))
        if tag not in shapes:
            q = mpc.miqp(x0, params)
            shapes[tag] = (q.n, q.m, q.binary.size)
        return u, sol

    mpc.step = step


def loop_arguments(doc: str, horizon: int, t_max: float) -> argparse.ArgumentParser:
    """The arguments of the benchmarks that record one closed loop of the manipulator
    (this one, resumed_nodes.py, predicted_root.py): its horizon, length, scenario,
    robot and controller settings."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--horizon", type=int, default=horizon)
    ap.add_argument("--t-max", type=float, default=t_max)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--robot", default="yumi_left")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a controller setting, as hmpc sweep --set (e.g. stagewise_swept=true)")
    return ap


def main() -> None:
    ap = loop_arguments(__doc__, 20, 6.0)
    ap.add_argument("--default-path", action="store_true",
                    help="the default backend and Python data instead of the fast path")
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    opts = {} if args.default_path else {"backend": "cbnb", "compiled": True}
    cfg = ControllerConfig(N=args.horizon, **opts).with_(**parse_settings(args.set))
    steps: list = []
    shapes: dict = {}

    class Recorded(HybridController):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            record(self.mpc, "main", steps, shapes)
            record(self.recovery, "recovery", steps, shapes)

    print(f"load before: {os.getloadavg()}")
    m, _ = run(load_robot(args.robot), load_scenario(args.scenario), Recorded, cfg,
               t_max=args.t_max)
    print(f"N = {args.horizon}, {args.robot} on {args.scenario}, {args.t_max} s: "
          f"{m['steps']} steps, minimum distance {m['min_distance_m']:.3f} m")
    groups: dict = collections.defaultdict(list)
    for tag, status, nodes, dt in steps:
        groups[(tag, status)].append((nodes, dt))
    print(f"{'problem':10s} {'status':22s} {'solves':>6s} {'nodes median / max':>20s} "
          f"{'ms median / max':>18s}")
    for (tag, status), rows in sorted(groups.items()):
        a = np.array(rows)
        print(f"{tag:10s} {status:22s} {len(a):6d} {np.median(a[:, 0]):10.0f} / "
              f"{a[:, 0].max():<7.0f} {1e3 * np.median(a[:, 1]):9.2f} / "
              f"{1e3 * a[:, 1].max():.2f}")
    for tag, (n, m_rows, nb) in shapes.items():
        print(f"{tag} MIQP (first step, presolved): {n} variables, {m_rows} rows, "
              f"{nb} binaries")
    print(f"load after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
