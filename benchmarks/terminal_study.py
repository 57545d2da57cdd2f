"""The hybrid MPC under the shield with and without the braking terminal row, on the
scripted scenarios, against ``scaling`` and ``ssm`` under the shield
(docs/safety.md, "The guarantee inside the MPC").

    python benchmarks/terminal_study.py [--robots yumi_left,panda,ur5]
        [--scenarios paper,repeated_reach,cross_path,reach_across,pass_by]
        [--horizons 5,10,20] [--workers 2] [--out results/terminal]
    python benchmarks/terminal_study.py --sizes      # the MIQP's size per robot and N

Settings (``hybrid``): ``shield=true``, ``time_budget=1.0``, ``N`` of ``--horizons``, and
either ``single`` (the paper's one swept volume for every stage) or ``terminal``
(``braking_terminal=true``: the stage-wise occupancy and the braking terminal row).
``scaling`` and ``ssm`` run under the shield with their defaults (N = 5).  The node budget
(400, the default; ``realtime`` off) bounds every MIQP, so no figure depends on the load.
Each run is one JSON file ``OUT/<robot>/<scenario>/<controller>_<setting>.json``
(metrics, audit, MIQP solve time median and p99 over the steps that solved one, wall
time); existing files are reused.  Prints a compact table (task time and interventions of every
setting, per robot and scenario) and one detailed table per robot, and writes them to
``OUT/terminal.md``; ``--report`` only prints what is there.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENARIOS = "paper,repeated_reach,cross_path,reach_across,pass_by"
VARIANTS = {"single": {}, "terminal": {"braking_terminal": True}}


def settings(controller: str, variant: str, N: int) -> dict:
    """The ControllerConfig fields of one run."""
    if controller != "hybrid":
        return {"shield": True}
    return {"shield": True, "time_budget": 1.0, "N": N, **VARIANTS[variant]}


def tag(controller: str, variant: str, N: int) -> str:
    return f"{controller}_{variant}_N{N}" if controller == "hybrid" else controller


def one(job) -> str:
    """Run one (robot, scenario, controller, variant, N) unless its file exists."""
    out, robot_name, sc, controller, variant, N = job
    f = Path(out) / robot_name / sc / f"{tag(controller, variant, N)}.json"
    if f.is_file():
        return f"kept {f}"
    import logging

    logging.disable(logging.WARNING)
    from problems.manipulator import ControllerConfig
    from problems.manipulator.study.run import run
    from robots import load_robot
    from robots.human import load_scenario

    robot = load_robot(robot_name)
    t0 = time.perf_counter()
    m, log = run(robot, load_scenario(sc), controller,
                 ControllerConfig(**settings(controller, variant, N)), t_max=60.0)
    solves = np.asarray(log.solve_ms)
    solves = solves[solves > 0]
    m = {**m, "wall_s": time.perf_counter() - t0, "load": os.getloadavg()[0],
         "solve_ms_p50": float(np.median(solves)) if solves.size else None,
         "solve_ms_p99": float(np.percentile(solves, 99)) if solves.size else None}
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(m, indent=1, default=str))
    return (f"{robot_name} {sc} {tag(controller, variant, N)}: T={m['task_time_s']} "
            f"moving {m['contacts_moving']} interventions {m['shield_interventions']} "
            f"fallbacks {m['fallbacks']} wall {m['wall_s']:.0f} s")


def _time(m) -> str:
    return f"{m['task_time_s']:.2f}" if m["completed"] else f"> {m['steps'] * m['Ts']:.0f}"


def _ms(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def table(out: Path, robot: str, scenarios, horizons) -> str:
    """One robot's rows: per scenario and setting, time, contacts, interventions."""
    lines = [f"### {robot}", "",
             "| scenario | controller | task time (s) | moving / at-rest contacts | "
             "interventions | fallbacks | MIQP solve p50 / p99 (ms) | time / scaling |",
             "|---|---|---|---|---|---|---|---|"]
    for sc in scenarios:
        folder = out / robot / sc
        ref = folder / "scaling.json"
        ref = json.loads(ref.read_text()) if ref.is_file() else None
        rows = [("hybrid", v, N) for N in horizons for v in VARIANTS] + \
            [("scaling", "", 5), ("ssm", "", 5)]
        for c, v, N in rows:
            f = folder / f"{tag(c, v, N)}.json"
            if not f.is_file():
                continue
            m = json.loads(f.read_text())
            ratio = (f"{m['task_time_s'] / ref['task_time_s']:.2f}" if ref and m["completed"]
                     and ref["completed"] else "-")
            name = f"hybrid N={N} {v}" if c == "hybrid" else c
            lines.append(f"| {sc} | {name} | {_time(m)} | {m['contacts_moving']} / "
                         f"{m['contacts_at_rest']} | {m['shield_interventions']} | "
                         f"{m['fallbacks']} | {_ms(m['solve_ms_p50'])} / "
                         f"{_ms(m['solve_ms_p99'])} | {ratio} |")
    return "\n".join(lines) + "\n"


def compact(out: Path, robots, scenarios, horizons) -> str:
    """One row per robot and scenario: task time (s) and interventions of every setting,
    the hybrid's moving contacts summed (must be 0)."""
    cols = [("hybrid", v, N) for N in horizons for v in VARIANTS] + \
        [("scaling", "", 5), ("ssm", "", 5)]
    head = [f"hybrid N={N} {v}" if c == "hybrid" else c for c, v, N in cols]
    lines = ["| robot | scenario | " + " | ".join(head) + " | moving contacts, all |",
             "|" + "---|" * (len(cols) + 3)]
    for r in robots:
        for sc in scenarios:
            cells, moving = [], 0
            for c, v, N in cols:
                f = out / r / sc / f"{tag(c, v, N)}.json"
                if not f.is_file():
                    cells.append("not run")
                    continue
                m = json.loads(f.read_text())
                moving += m["contacts_moving"]
                cells.append(f"{_time(m)} ({m['shield_interventions']})")
            lines.append(f"| {r} | {sc} | " + " | ".join(cells) + f" | {moving} |")
    return "\n".join(lines) + "\n"


def sizes(robots, horizons) -> str:
    """The per-step MIQP's size (variables, rows, binaries) at the paper scenario's first
    step, single volume against the terminal row."""
    import logging

    logging.disable(logging.WARNING)
    from problems.manipulator import ControllerConfig
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.task import task_configurations
    from robots import load_robot
    from robots.human import load_scenario

    lines = ["| robot | N | single: variables / rows / binaries | terminal: variables / "
             "rows / binaries |", "|---|---|---|---|"]
    for name in robots:
        robot = load_robot(name)
        human = load_scenario("paper").state(0.0)
        q = task_configurations(robot)["place"]
        target = task_configurations(robot)["pick"]
        for N in horizons:
            cells = []
            for v in VARIANTS:
                ctrl = HybridController(robot, ControllerConfig(N=N, **VARIANTS[v]))
                params, _, _ = ctrl.parameters(q, np.zeros(robot.n), target, human)
                miqp = ctrl.mpc.miqp(np.concatenate([q, np.zeros(robot.n)]), params)
                cells.append(f"{miqp.A.shape[1]} / {miqp.A.shape[0]} / {len(miqp.binary)}")
            lines.append(f"| {name} | {N} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default="yumi_left,panda,ur5")
    ap.add_argument("--scenarios", default=SCENARIOS)
    ap.add_argument("--horizons", default="5,10,20")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="results/terminal")
    ap.add_argument("--sizes", action="store_true")
    ap.add_argument("--report", action="store_true", help="only print the tables")
    a = ap.parse_args(argv)
    robots, scenarios = a.robots.split(","), a.scenarios.split(",")
    horizons = [int(x) for x in a.horizons.split(",")]
    if a.sizes:
        print(sizes(robots, horizons))
        return
    out = Path(a.out)
    if not a.report:
        jobs = [(str(out), r, s, c, v, N) for N in horizons for r in robots for s in scenarios
                for c, v in [("hybrid", "single"), ("hybrid", "terminal")]]
        jobs = [(str(out), r, s, c, "", 5) for r in robots for s in scenarios
                for c in ("scaling", "ssm")] + jobs
        t0 = time.perf_counter()
        with ProcessPoolExecutor(a.workers) as pool:
            for line in pool.map(one, jobs):
                print(line, flush=True)
        print(f"wall {time.perf_counter() - t0:.0f} s, load {os.getloadavg()}")
    text = compact(out, robots, scenarios, horizons) + "\n" + \
        "\n".join(table(out, r, scenarios, horizons) for r in robots)
    out.mkdir(parents=True, exist_ok=True)
    (out / "terminal.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
