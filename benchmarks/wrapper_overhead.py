"""What the registry and the cbnb wrapper add to the compiled tree's own C call.

    python benchmarks/wrapper_overhead.py [--root DIR] [--t-max 30] [--rounds 5]

Runs the hybrid controller on the paper scenario (fast path: cbnb over the compiled
data, N = 5) and, for the main MIQP of every step, takes ``HybridMPC.solve``'s wall time,
the registry-timed ``Solution.solve_time_s`` and the time of the tree's own C call
inside it (``cbnb._Call.run``, timed by a wrapper of this process only).  Then replays
the recorded steps ``--rounds`` times through the same path (``HybridMPC``'s step MIQP,
the held buffers where the code has them, and ``toolbox.backends.solve`` with one
solver memory).  Prints the medians and the 90th percentile of what the wrapper adds:
the registry-timed solve minus the C call (issue 14's item 2 asks for at most 20 us).

``--root DIR`` imports the toolbox from another checkout (e.g. a worktree of an older
commit), to compare two codes in one window: run it once per checkout, alternating.  The
times depend on the machine and its load (printed).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, help="the checkout to import (default: this one)")
    ap.add_argument("--t-max", type=float, default=30.0)
    ap.add_argument("--rounds", type=int, default=5)
    return ap.parse_args()


def main() -> None:
    args = _args()
    root = (args.root or Path(__file__).resolve().parents[1]).resolve()
    sys.path.insert(0, str(root))
    logging.disable(logging.WARNING)
    from problems.manipulator import ControllerConfig, HybridController
    from problems.manipulator.study import run
    from robots import load_robot
    from robots.human import load_scenario
    from toolbox import backends
    from toolbox.backends import cbnb
    from toolbox.mpc import HybridMPC

    tree: list[float] = []
    real_run = cbnb._Call.run

    def timed_run(self, *a):
        t0 = time.perf_counter()
        out = real_run(self, *a)
        tree.append(time.perf_counter() - t0)
        return out

    cbnb._Call.run = timed_run
    loop: list[tuple] = []
    real_solve = HybridMPC.solve

    def spy(self, x0, params=None, **kw):
        n0 = len(tree)
        t0 = time.perf_counter()
        sol = real_solve(self, x0, params, **kw)
        loop.append((self, time.perf_counter() - t0, sol.solve_time_s, sum(tree[n0:]),
                     np.array(x0, float), params, kw.get("previous"), kw.get("warm_start")))
        return sol

    HybridMPC.solve = spy
    print(f"toolbox from {root}; load before {os.getloadavg()}")
    cfg = ControllerConfig(N=5, backend="cbnb", compiled=True)
    run(load_robot("yumi_left"), load_scenario("paper"), HybridController, cfg,
        t_max=args.t_max)
    HybridMPC.solve = real_solve
    mpc = loop[0][0]
    main_steps = [r for r in loop if r[0] is mpc]
    a = np.array([r[1:4] for r in main_steps])
    _report(f"in the loop ({len(main_steps)} main MIQPs)", a[:, 0], a[:, 1], a[:, 2])

    step_miqp = getattr(mpc, "_step_miqp", None)   # (older code: the copies)
    replayed = []
    mem = cbnb.Memory()
    for _ in range(args.rounds):
        for (_, _, _, _, x0, params, prev, warm) in main_steps:
            n0 = len(tree)
            t0 = time.perf_counter()
            pvec = mpc.parameter_vector(x0, params, prev)
            q = step_miqp(pvec, "cbnb") if step_miqp else mpc._numeric(pvec)
            sol = backends.solve(q, "cbnb", memory=mem, warm_start=warm)
            replayed.append((time.perf_counter() - t0, sol.solve_time_s, sum(tree[n0:])))
    b = np.array(replayed)
    _report(f"replayed ({args.rounds} rounds, the step MIQP and the registry)", b[:, 0],
            b[:, 1], b[:, 2])
    print(f"load after {os.getloadavg()}")


def _report(what: str, whole: np.ndarray, timed: np.ndarray, tree: np.ndarray) -> None:
    us = 1e6
    print(f"{what}:")
    print(f"  whole (solve, or step MIQP + registry) median {np.median(whole) * us:7.1f} us")
    print(f"  registry-timed solve                    median {np.median(timed) * us:7.1f} us")
    print(f"  the tree's C call                       median {np.median(tree) * us:7.1f} us")
    extra = timed - tree
    print(f"  the wrapper (registry-timed - C call)   median {np.median(extra) * us:7.1f} us,"
          f" p90 {np.percentile(extra, 90) * us:.1f} us")


if __name__ == "__main__":
    main()
