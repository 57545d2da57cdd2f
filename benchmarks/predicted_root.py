"""The compiled tree's root from the last working set, against DAQP's root
(``root_daqp``), on the MIQPs of one closed loop replayed in order, in the same run;
with ``--reference cutoff``, its node QPs stopped at the incumbent's bound against
node QPs solved to their end (``cutoff=False``).

    python benchmarks/predicted_root.py [--horizon 5] [--t-max 30] [--scenario paper]
        [--robot yumi_left] [--repeats 2] [--reference root|cutoff] [--set NAME=VALUE ...]

Runs the hybrid controller on the fast path (cbnb over the compiled data) with the
settings given and records every MIQP its two problems solve, as solved (the state,
parameters, previous binaries and warm start of the step).  Then replays each problem's
sequence in order ``--repeats`` times, with one solver memory per way (as a controller
carries it), solving every step both ways, alternating which goes first:

* predicted (the default): after a solve whose root relaxation was the answer, the root
  QP is solved directly on the last root's working set and taken when its KKT check
  certifies it and it is integral; else DAQP solves it;
* DAQP's root (``root_daqp=True``): DAQP solves every root, warm-started from the last
  working set.

Prints, per problem: the solves, how many roots were predicted, the C call's median and
p99 for both ways with their ratio, the same over the predicted steps and over the
optimal steps that were not; and whether every status, optimal cost (1e-9 relative) and
QP count agree.  No time limit, so the trees do not depend on the machine; the times
do (the load is printed before and after).
"""

from __future__ import annotations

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
from toolbox.mpc import HybridMPC


def recorded_steps(cfg: ControllerConfig, robot: str, scenario: str, t_max: float) -> list:
    """``(problem, MIQP, warm start)`` of every ``HybridMPC.solve`` of a closed loop, in
    order (the MIQP formed again from the solve's arguments)."""
    out: list = []
    real = HybridMPC.solve
    names: dict[int, str] = {}

    def solve(self, x0, params=None, **kw):
        q = self.miqp(x0, params, kw.get("previous"))
        ws = kw.get("warm_start")
        out.append((names.setdefault(id(self), f"problem {len(names)}"), q,
                    None if ws is None else np.array(ws, float)))
        return real(self, x0, params, **kw)

    class Named(HybridController):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            names[id(self.mpc)], names[id(self.recovery)] = "main", "recovery"

    HybridMPC.solve = solve
    try:
        run(load_robot(robot), load_scenario(scenario), Named, cfg, t_max=t_max)
    finally:
        HybridMPC.solve = real
    return out


def tree_solve(call: cbnb._Call, q, warm, memory: cbnb.Memory, node_limit: int,
               reference: str, way: int) -> tuple:
    """(status, cost, QPs, predicted, s) of one compiled-tree solve with ``memory``; way
    1 is the reference (DAQP's root, or every node QP solved to its end)."""
    call.load(q, warm)
    root_daqp, cutoff = bool(way) and reference == "root", not (way and reference == "cutoff")
    t0 = time.perf_counter()
    res = call.run(node_limit, None, True, False, memory.pointer, False, root_daqp, cutoff)
    dt = time.perf_counter() - t0
    return int(res.status), float(res.cost), int(res.nodes), int(res.predicted), dt


def replay(steps: list, node_limit: int, repeats: int, reference: str) -> tuple[dict, dict]:
    """Every step both ways, in order, one memory per problem and way: the first
    repeat's results and every repeat's times, keyed by (step, way)."""
    first, times = {}, {}
    for rep in range(repeats):
        memories = {(tag, way): cbnb.Memory() for tag, *_ in steps for way in (0, 1)}
        calls = {way: cbnb._Call() for way in (0, 1)}
        for i, (tag, q, warm) in enumerate(steps):
            for way in ((0, 1) if (i + rep) % 2 == 0 else (1, 0)):
                r = tree_solve(calls[way], q, warm, memories[(tag, way)], node_limit,
                               reference, way)
                first.setdefault((i, way), r)
                times.setdefault((i, way), []).append(r[4])
    return first, times


def row(label: str, idx: list, times: dict) -> str:
    if not idx:
        return f"  {label:34s}      0"
    a = np.array([min(times[(i, 0)]) for i in idx]) * 1e6
    b = np.array([min(times[(i, 1)]) for i in idx]) * 1e6
    return (f"  {label:34s} {len(idx):6d}  {np.median(a):8.1f} / {np.percentile(a, 99):<8.1f}"
            f" {np.median(b):8.1f} / {np.percentile(b, 99):<8.1f} "
            f"{np.median(a) / np.median(b):6.2f}")


def main() -> None:
    ap = loop_arguments(__doc__, 5, 30.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--reference", choices=("root", "cutoff"), default="root",
                    help="root: against DAQP's root; cutoff: against node QPs solved to "
                         "their end")
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    cfg = ControllerConfig(N=args.horizon, backend="cbnb", compiled=True).with_(
        **parse_settings(args.set))
    print(f"load before: {os.getloadavg()}")
    steps = recorded_steps(cfg, args.robot, args.scenario, args.t_max)
    first, times = replay(steps, cfg.node_budget, args.repeats, args.reference)
    disagree = sum(
        1 for i in range(len(steps))
        if first[(i, 0)][0] != first[(i, 1)][0] or first[(i, 0)][2] != first[(i, 1)][2]
        or (first[(i, 0)][0] == 0 and abs(first[(i, 0)][1] - first[(i, 1)][1])
            > 1e-9 * (1 + abs(first[(i, 1)][1]))))
    print(f"N = {args.horizon}, {args.robot} on {args.scenario}, {args.t_max} s, settings "
          f"{parse_settings(args.set) or 'paper'}: {len(steps)} MIQPs, {args.repeats} "
          f"repeats each way; C call in us, best of the repeats")
    ref = "DAQP root" if args.reference == "root" else "to the end"
    print(f"  {'':34s} {'solves':>6s}  {'default med / p99':>19s} "
          f"{ref + ' med / p99':>19s} {'ratio':>6s}")
    for tag in dict.fromkeys(tag for tag, *_ in steps):
        idx = [i for i, s in enumerate(steps) if s[0] == tag]
        pred = [i for i in idx if first[(i, 0)][3]]
        other = [i for i in idx if not first[(i, 0)][3] and first[(i, 0)][0] == 0]
        print(row(f"{tag}, all", idx, times))
        print(row(f"{tag}, root predicted", pred, times))
        print(row(f"{tag}, optimal, root by DAQP", other, times))
    print(f"statuses, optimal costs and QP counts: {len(steps) - disagree} of {len(steps)} "
          "agree")
    print(f"load after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
