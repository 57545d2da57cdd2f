"""The exported C MIQP step with each tree (``toolbox.export.generate(..., tree=)``), on
the same recorded manipulator steps, in one run.

    python benchmarks/export_tree.py [--record-s 12] [--repeats 5] [--scenario paper]

Records a closed loop of the manipulator (YuMi-left, Python hybrid controller), exports
its MIQP step twice (``tree="hmpc"``: the toolbox's stage-wise tree of backend cbnb over
DAQP's QPs; ``tree="daqp"``: DAQP's own branch and bound) under
``~/.cache/hmpc/bench/export-tree/`` (rebuilt only when the controller changes), and
prints for each: the whole C step (data evaluation, presolve, branch and bound, the
answer) timed inside C by the check program, once per step and best of ``--repeats``
per step (median, p99, max), whether every step matched the Python controller, and the
QPs per step (median, mean, max; for the toolbox's tree also with bnb's relaxation).
The machine's load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from toolbox import export
from toolbox.export.daqp_source import cache_dir


def c_times(folder: Path, name: str, repeats: int) -> list[str]:
    """The check program's lines: once per step, then best of ``repeats``."""
    lines = []
    for r in (1, repeats):
        t = export.check_times(folder, name, r)
        label = "once per step" if r == 1 else f"best of {r} per step"
        lines.append(f"  C step ({label}):".ljust(34) + f"median {t.median_us} us  "
                     f"p99 {t.p99_us} us  max {t.max_us} us  "
                     f"[matched {t.matched} of {t.total}]")
    return lines


def node_counts(ctrl, mpc, steps) -> np.ndarray:
    """QPs of each recorded step, the steps run in order through the loaded library."""
    counts = []
    for x0, params, prev in steps:
        pvec = mpc.parameter_vector(x0, params, prev)
        ctrl.raw_step(x0, pvec[len(x0):])
        counts.append(ctrl.nodes())
    return np.asarray(counts)


def describe_nodes(label: str, nodes: np.ndarray) -> str:
    return (f"  {label}:".ljust(34) + f"median {np.median(nodes):.0f}  mean "
            f"{nodes.mean():.2f}  max {nodes.max()}")


def main(argv: list[str] | None = None) -> int:
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run
    from problems.manipulator.study.output import quiet_loggers
    from robots import load_robot
    from robots.human import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record-s", type=float, default=12.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scenario", default="paper")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    robot = load_robot("yumi_left")
    with quiet_loggers("problems", "toolbox"):   # the recorded loop's infeasible steps
        rec, _ = record_run(robot, load_scenario(args.scenario), t_max=args.record_s)
    py = HybridController(robot)
    print(f"{len(rec.step)} recorded MIQP steps ({args.scenario}, {args.record_s} s)")
    for tree in export.TREES:
        out = cache_dir() / "bench" / "export-tree" / tree
        export.generate(py.mpc, out, "manipulator", params=rec.step[0][1],
                        test_cases=rec.step, tree=tree)
        export.build(out, check=False)
        print(f"tree={tree}:")
        print("\n".join(c_times(out, "manipulator", args.repeats)))
        ctrl = export.load(out)
        print(describe_nodes("QPs per step", node_counts(ctrl, py.mpc, rec.step)))
        if tree == "hmpc":
            ctrl.set_tighten(False)
            print(describe_nodes("QPs per step, bnb's relaxation",
                                 node_counts(ctrl, py.mpc, rec.step)))
            ctrl.set_tighten(True)
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
