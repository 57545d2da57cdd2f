"""The exported C step beside the Python controller, on the same inputs, in one run.

    python benchmarks/export.py [--states 300] [--horizon 5]

Exports Bemporad-Morari (condensed, ``eliminate=False`` as the export needs today),
builds it with gcc -O3, and times, on the same seeded initial states: the C step called
through ctypes (``ExportedController.raw_step``), ``HybridMPC.solve`` in Python, and the
Python daqp backend alone on the same MIQPs.  Prints median, p99 and max, and how many
first inputs agreed (1e-8) or had equal optimal costs (1e-6 rel).
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from problems import bemporad_morari
from toolbox import export
from toolbox.backends import solve
from toolbox.mpc import HybridMPC


def stats(seconds: list[float]) -> str:
    a = np.asarray(seconds) * 1e3
    return f"median {np.median(a):.3f}  p99 {np.percentile(a, 99):.3f}  max {a.max():.3f} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", type=int, default=300)
    ap.add_argument("--horizon", type=int, default=5)
    args = ap.parse_args()
    p = bemporad_morari.build(horizon=args.horizon)
    mpc = HybridMPC(p.system, p.cost, p.horizon, eliminate=False)
    rng = np.random.default_rng(0)
    states = rng.uniform(-10, 10, (args.states, 2))
    with tempfile.TemporaryDirectory() as tmp:
        export.generate(mpc, tmp, "bm")
        export.build(tmp)
        ctrl = export.load(tmp)
        t_c, t_py, t_be, agree, both = [], [], [], 0, 0
        for x0 in states:
            pvec = mpc.parameter_vector(x0)
            t0 = time.perf_counter()
            out = ctrl.raw_step(x0, pvec[x0.size:])
            t_c.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sol = mpc.solve(x0)
            t_py.append(time.perf_counter() - t0)
            q = mpc.miqp(x0)
            t0 = time.perf_counter()
            solve(q, "daqp")
            t_be.append(time.perf_counter() - t0)
            if sol.ok:
                both += 1
                u0, _, cost = out[0], out[1], out[2]
                if np.allclose(u0, mpc.first_input(sol), atol=1e-8) or \
                        abs(cost - sol.cost) <= 1e-6 * max(1.0, abs(sol.cost)):
                    agree += 1
    print(f"Bemporad-Morari N={args.horizon}, {args.states} states in [-10, 10]^2")
    print(f"C step through ctypes:        {stats(t_c)}")
    print(f"HybridMPC.solve (Python):     {stats(t_py)}")
    print(f"Python daqp backend alone:    {stats(t_be)}")
    print(f"agreement where Python found a solution: {agree}/{both}")
    print(f"ratio of medians Python / C: {np.median(t_py) / np.median(t_c):.1f}")


if __name__ == "__main__":
    main()
