"""The closed-loop audit's cost per step, on the same recorded steps, in the same process:

* ``reference``: one call of the human model and one distance evaluation per instant
  (``audit.true_distance_reference``);
* ``per instant``: one call of the human model for the step's instants, one generated
  distance evaluation per instant (the audit until 2026-12-17);
* ``batched``: the audit now, one human call and one generated function mapped over the
  instants (kinematics and distances).

    python benchmarks/audit_speed.py [--t-max 10] [--repeat 3]

Prints the median time per step of each (ms), their ratios and the machine's load.
"""

from __future__ import annotations

import argparse
import logging
import os
import time

import numpy as np

from problems.manipulator import ControllerConfig
from problems.manipulator.study import run
from problems.manipulator.study.audit import (
    SUBSTEPS,
    _distances,
    _state_at,
    true_distance,
    true_distance_reference,
)
from robots import load_robot
from robots.human import load_scenario


def _per_step(fn, steps, repeat: int) -> np.ndarray:
    out = []
    for _ in range(repeat):
        for args in steps:
            t0 = time.perf_counter()
            fn(*args)
            out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


def per_instant(robot, q0, qd0, u, human_at, t, Ts, human0) -> float:
    """The audit until 2026-12-17: the human batched, the distances instant by instant."""
    taus = Ts * np.arange(SUBSTEPS + 1) / SUBSTEPS
    batch = human_at(t + taus)
    best = np.inf
    for i, tau in enumerate(taus):
        q, _ = _state_at(q0, qd0, u, float(tau))
        h = human0 if i == 0 else batch.at(i)
        best = min(best, float(_distances(robot, q, h)[1].distance.min()))
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--t-max", type=float, default=10.0)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    logging.disable(logging.WARNING)
    yumi, paper = load_robot("yumi_left"), load_scenario("paper")
    metrics, log = run(yumi, paper, "hybrid", ControllerConfig(), t_max=a.t_max)
    Ts = metrics["Ts"]
    # the human at t is the one the controller was given (the loop has it already)
    rows = [(np.asarray(log.q[k]), np.asarray(log.qd[k]), np.asarray(log.u[k]), t,
             paper.state(t)) for k, t in enumerate(log.t)]
    fast = _per_step(lambda q, qd, u, t, h: true_distance(yumi, q, qd, u, paper.state, t, Ts,
                                                          h), rows, a.repeat)
    ref = _per_step(lambda q, qd, u, t, h: true_distance_reference(yumi, q, qd, u,
                                                                   paper.state, t, Ts),
                    rows, a.repeat)
    mid = _per_step(lambda q, qd, u, t, h: per_instant(yumi, q, qd, u, paper.state, t, Ts, h),
                    rows, a.repeat)
    same = max(abs(true_distance(yumi, *r[:3], paper.state, r[3], Ts, r[4]) -
                   per_instant(yumi, *r[:3], paper.state, r[3], Ts, r[4])) for r in rows)
    print(f"{len(rows)} steps x {a.repeat}; load average {os.getloadavg()[0]:.2f}; "
          f"largest difference batched - per instant {same:.1e} m")
    print(f"audit per step, median ms: reference {np.median(ref):.3f}, per instant "
          f"{np.median(mid):.3f}, batched {np.median(fast):.3f}; batched / per instant "
          f"{np.median(fast) / np.median(mid):.2f}, batched / reference "
          f"{np.median(fast) / np.median(ref):.2f}")


if __name__ == "__main__":
    main()
