"""Per-step cost of the braking terminal row: the same recorded MIQPs solved with and
without the row, interleaved (docs/benchmarks.md, "The braking terminal row").

    python benchmarks/terminal_step.py [--robots yumi_left,panda,ur5] [--horizons 5,10,20]
        [--scenario paper] [--t-max 15] [--every 3]

For each robot and N: the shielded hybrid with ``braking_terminal=true`` runs the
scenario for ``--t-max`` s; every ``--every``-th MIQP it solves is recorded (state and
parameters).  Each recorded MIQP is then solved by the controller's own MPC (with the
row) and by the MPC of ``stagewise_swept=true`` (the same stage rows, no braking row),
one after the other, with the run's node budget.  Printed: the MIQP's size (variables,
rows, binaries of the first recorded step), and the solve times (median, p99, ms) of
both; the ratio of the medians is the figure that survives the load.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def record(robot, scenario, N: int, t_max: float, every: int):
    """(x0, params) of every ``every``-th MIQP of a shielded run with the row."""
    from problems.manipulator import ControllerConfig
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.run import run

    seen = []

    class Recording(HybridController):
        def command(self, t, q, qd, target, human):
            if len(seen) < 10_000:
                step = self.mpc.step

                def recorded(x0, params, **kw):
                    seen.append((np.array(x0), dict(params)))
                    return step(x0, params, **kw)
                self.mpc.step = recorded
                try:
                    return super().command(t, q, qd, target, human)
                finally:
                    self.mpc.step = step
            return super().command(t, q, qd, target, human)

    cfg = ControllerConfig(N=N, shield=True, braking_terminal=True)
    run(robot, scenario, Recording, cfg, t_max=t_max)
    return seen[1::every], cfg       # [0] is the warm-up step


def timed(mpc, x0, params, limits) -> float:
    t0 = time.perf_counter()
    mpc.solve(x0, params, **limits)
    return (time.perf_counter() - t0) * 1e3


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default="yumi_left,panda,ur5")
    ap.add_argument("--horizons", default="5,10,20")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--t-max", type=float, default=15.0)
    ap.add_argument("--every", type=int, default=3)
    a = ap.parse_args(argv)
    logging.disable(logging.WARNING)
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.hybrid_model import BRAKING_PARAMETERS
    from robots import load_robot
    from robots.human import load_scenario

    print(f"load average at start {os.getloadavg()}")
    print("| robot | N | MIQPs | without the row: variables / rows / binaries | with | "
          "solve without (ms): median / p99 | with: median / p99 | median ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for name in a.robots.split(","):
        robot = load_robot(name)
        for N in (int(x) for x in a.horizons.split(",")):
            steps, cfg = record(robot, load_scenario(a.scenario), N, a.t_max, a.every)
            with_row = HybridController(robot, cfg).mpc
            without = HybridController(robot, cfg.with_(braking_terminal=False,
                                                        stagewise_swept=True)).mpc
            limits = cfg.solve_limits()
            tw, to = [], []
            for x0, p in steps:
                plain = {k: v for k, v in p.items() if k not in BRAKING_PARAMETERS}
                to.append(timed(without, x0, plain, limits))
                tw.append(timed(with_row, x0, p, limits))
            x0, p = steps[0]
            plain = {k: v for k, v in p.items() if k not in BRAKING_PARAMETERS}
            sizes = []
            for mpc, params in ((without, plain), (with_row, p)):
                m = mpc.miqp(x0, params)
                sizes.append(f"{m.A.shape[1]} / {m.A.shape[0]} / {len(m.binary)}")
            print(f"| {name} | {N} | {len(steps)} | {sizes[0]} | {sizes[1]} | "
                  f"{np.median(to):.2f} / {np.percentile(to, 99):.2f} | "
                  f"{np.median(tw):.2f} / {np.percentile(tw, 99):.2f} | "
                  f"{np.median(tw) / np.median(to):.2f} |", flush=True)
    print(f"load average at end {os.getloadavg()}")


if __name__ == "__main__":
    main()
