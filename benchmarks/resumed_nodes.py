"""The compiled tree's node QPs continued from their parent's DAQP state, against warm
set-ups (``warm_only``), on the MIQPs of one closed loop, in the same run.

    python benchmarks/resumed_nodes.py [--horizon 10] [--t-max 20] [--scenario paper]
        [--robot yumi_left] [--repeats 2] [--set NAME=VALUE ...]

Runs the hybrid controller on the fast path (cbnb over the compiled data) with the
settings given, records every MIQP its steps solve (the main one of every step, the
recovery one where the main one is infeasible), then solves each recorded MIQP with the
compiled tree both ways, alternating which goes first, ``--repeats`` times:

* resumed (the default): a child QP continues from its parent's working set, multipliers
  and LDL factors, with only its branched binaries entered as equalities;
* warm (``warm_only=True``): every node forms its working set again from its parent's
  final one (the tree before the resumed nodes).

Prints, per problem and status: the solves, the median QPs, the share of QPs below a
root that were resumed, DAQP's iterations per QP, and the C call's median and p99 time
for both ways with their ratio; and whether every status and optimal cost agree
(1e-9 relative).  The node budget is the controller's (``node_budget``); there is no
time limit, so the trees do not depend on the machine.  The times do (the machine's
load is printed before and after).
"""

from __future__ import annotations

import collections
import logging
import os
import time

import numpy as np
from recovery_solves import loop_arguments

from problems.manipulator import ControllerConfig, HybridController
from problems.manipulator.study import run
from problems.manipulator.study.options import parse_settings
from robots import load_robot
from robots.human import load_scenario
from toolbox.backends import cbnb


def recorded_miqps(cfg: ControllerConfig, robot: str, scenario: str, t_max: float) -> list:
    """``(problem, MIQP)`` of every ``HybridMPC.step`` of a closed loop (formed again from
    the step's state and parameters after the step)."""
    out: list = []

    def wrap(mpc, tag: str) -> None:
        real = mpc.step

        def step(x0, params=None, **kw):
            u, sol = real(x0, params, **kw)
            out.append((tag, mpc.miqp(x0, params)))
            return u, sol

        mpc.step = step

    class Recorded(HybridController):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            wrap(self.mpc, "main")
            wrap(self.recovery, "recovery")

    run(load_robot(robot), load_scenario(scenario), Recorded, cfg, t_max=t_max)
    return out


def tree_solve(q, node_limit: int, warm_only: bool) -> tuple:
    """(status, cost, QPs, resumed, iterations, s) of one compiled-tree solve."""
    call = cbnb._Call()
    call.load(q, None)
    t0 = time.perf_counter()
    res = call.run(node_limit, None, True, False, None, warm_only)
    dt = time.perf_counter() - t0
    return int(res.status), float(res.cost), int(res.nodes), int(res.resumed), \
        int(res.iterations), dt


def main() -> None:
    ap = loop_arguments(__doc__, 10, 20.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    cfg = ControllerConfig(N=args.horizon, backend="cbnb", compiled=True).with_(
        **parse_settings(args.set))
    print(f"load before: {os.getloadavg()}")
    miqps = recorded_miqps(cfg, args.robot, args.scenario, args.t_max)
    tree_solve(miqps[0][1], cfg.node_budget, False)          # the library built, warm
    times = {False: collections.defaultdict(list), True: collections.defaultdict(list)}
    first: dict = {}
    for rep in range(args.repeats):
        for i, (_, q) in enumerate(miqps):
            order = (False, True) if (i + rep) % 2 == 0 else (True, False)
            for warm_only in order:
                r = tree_solve(q, cfg.node_budget, warm_only)
                times[warm_only][i].append(r[5])
                first.setdefault((i, warm_only), r)
    groups: dict = collections.defaultdict(list)
    disagree = 0
    for i, (tag, _) in enumerate(miqps):
        a, b = first[(i, False)], first[(i, True)]
        if a[0] != b[0] or (a[0] in (0, 3) and abs(a[1] - b[1]) > 1e-9 * (1 + abs(b[1]))):
            disagree += 1
        groups[(tag, a[0])].append(i)
    names = {0: "optimal", 1: "infeasible", 3: "node limit"}
    print(f"N = {args.horizon}, {args.robot} on {args.scenario}, {args.t_max} s, "
          f"settings {parse_settings(args.set) or 'paper'}: {len(miqps)} MIQPs, "
          f"{args.repeats} repeats each way")
    print(f"{'problem':9s} {'status':11s} {'solves':>6s} {'QPs':>5s} {'resumed':>8s} "
          f"{'it/QP res.':>10s} {'it/QP warm':>10s} {'resumed ms med / p99':>21s} "
          f"{'warm ms med / p99':>18s} {'ratio med':>9s}")
    for (tag, status), idx in sorted(groups.items()):
        res = [first[(i, False)] for i in idx]
        warm = [first[(i, True)] for i in idx]
        below = sum(r[2] - 1 for r in res)
        share = f"{sum(r[3] for r in res) / below:.1%}" if below else "-"
        t_res = np.array([min(times[False][i]) for i in idx]) * 1e3
        t_warm = np.array([min(times[True][i]) for i in idx]) * 1e3
        print(f"{tag:9s} {names.get(status, str(status)):11s} {len(idx):6d} "
              f"{np.median([r[2] for r in res]):5.0f} {share:>8s} "
              f"{sum(r[4] for r in res) / sum(r[2] for r in res):10.1f} "
              f"{sum(r[4] for r in warm) / sum(r[2] for r in warm):10.1f} "
              f"{np.median(t_res):10.3f} / {np.percentile(t_res, 99):<8.3f} "
              f"{np.median(t_warm):7.3f} / {np.percentile(t_warm, 99):<8.3f} "
              f"{np.median(t_res) / np.median(t_warm):9.2f}")
    print(f"statuses and optimal costs: {len(miqps) - disagree} of {len(miqps)} agree")
    print(f"load after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
