"""Where the shielded hybrid's interventions come from: which command the shield refused.

    python benchmarks/shield_interventions.py [--robots yumi_left,panda,ur5]
        [--scenarios paper,repeated_reach,cross_path,reach_across,pass_by]
        [--settings single,stagewise,terminal,first,first+terminal] [--N 5]
        [--t-max 60] [--workers 1]

Runs the hybrid MPC behind the shield (``shield=true``, ``time_budget=1.0``, the default
node budget) on each scripted scenario and robot, once per setting of its safety rows:
``single`` (the paper's one volume over the horizon), ``stagewise`` (stage h against the
occupancy at h Ts), ``terminal`` (stage-wise plus the braking terminal row), ``first``
(stage-wise plus the first-step braking row) and ``first+terminal`` (both rows), and
counts every intervention by the source of the refused command:

* ``MIQP``: the optimal (or time-limited incumbent) answer of the MIQP with its hard rows;
* ``recovery``: the recovery MIQP (slacked rows), solved when the hard rows admit none;
* ``evasive/brake``: the one-step evasive QP or the controller's own braking stop.

Prints one Markdown row per run and a total per setting; the closed loops are
deterministic (the node budget, not a clock, bounds the search), so the figures repeat.
"""

from __future__ import annotations

import argparse
import collections
from concurrent.futures import ProcessPoolExecutor

SCENARIOS = "paper,repeated_reach,cross_path,reach_across,pass_by"
SETTINGS = {"single": {}, "stagewise": {"stagewise_swept": True},
            "terminal": {"braking_terminal": True}, "first": {"braking_first": True},
            "first+terminal": {"braking_first": True, "braking_terminal": True}}
SOURCES = ("MIQP", "recovery", "evasive/brake")


def source(info: dict) -> str:
    """The source of a refused command, from the info of the shield's braking step."""
    mode, status = info.get("shield_refused_mode"), info.get("status")
    if mode == "fallback":
        return "evasive/brake"
    return "recovery" if status == "recovery" else "MIQP"


def one(job: tuple) -> dict:
    """Run one (robot, scenario, setting) and count its interventions by source."""
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.study.output import quiet_loggers
    from problems.manipulator.study.run import run
    from robots.human.scenario import load_scenario
    from robots.loader import load_robot

    robot, scenario, setting, N, t_max = job
    cfg = ControllerConfig(shield=True, time_budget=1.0, N=N, **SETTINGS[setting])
    counts: collections.Counter = collections.Counter()
    steps: collections.Counter = collections.Counter()

    def on_step(d) -> None:
        steps[d.info.get("status", "none")] += 1
        if d.info.get("shield") == "brake":
            counts[source(d.info)] += 1

    with quiet_loggers("problems", "toolbox"):
        m, _ = run(load_robot(robot), load_scenario(scenario), "hybrid", cfg, t_max=t_max,
                   on_step=on_step)
    return {"robot": robot, "scenario": scenario, "setting": setting,
            "time": m["task_time_s"] if m["completed"] else None,
            "interventions": m["shield_interventions"], "counts": dict(counts),
            "recovery_steps": steps.get("recovery", 0), "steps": sum(steps.values()),
            "moving": m["contacts_moving"]}


def table(results: list[dict]) -> str:
    """The Markdown table of the runs and the totals per setting."""
    lines = ["| robot | scenario | setting | task time (s) | interventions | "
             + " | ".join(f"of which {s}" for s in SOURCES)
             + " | recovery steps / steps | moving contacts |",
             "|---" * (7 + len(SOURCES)) + "|"]
    total: dict = collections.defaultdict(collections.Counter)
    for r in results:
        t = f"{r['time']:.2f}" if r["time"] is not None else "-"
        c = [r["counts"].get(s, 0) for s in SOURCES]
        lines.append(f"| {r['robot']} | {r['scenario']} | {r['setting']} | {t} | "
                     f"{r['interventions']} | " + " | ".join(map(str, c))
                     + f" | {r['recovery_steps']} / {r['steps']} | {r['moving']} |")
        total[r["setting"]].update(dict(zip(SOURCES, c, strict=True), all=r["interventions"],
                                        rec=r["recovery_steps"], steps=r["steps"]))
    lines.append("")
    for s, c in total.items():
        share = {k: (100.0 * c[k] / c["all"] if c["all"] else 0.0) for k in SOURCES}
        lines.append(f"- {s}: {c['all']} interventions; "
                     + ", ".join(f"{k} {c[k]} ({share[k]:.0f} %)" for k in SOURCES)
                     + f"; recovery MIQP on {c['rec']} of {c['steps']} steps")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="yumi_left,panda,ur5")
    ap.add_argument("--scenarios", default=SCENARIOS)
    ap.add_argument("--settings", default="single,stagewise,terminal,first")
    ap.add_argument("--N", type=int, default=5)
    ap.add_argument("--t-max", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args(argv)
    for s in a.settings.split(","):
        if s not in SETTINGS:
            ap.error(f"unknown setting {s!r}; use some of {', '.join(SETTINGS)}")
    jobs = [(r, s, st, a.N, a.t_max) for st in a.settings.split(",")
            for r in a.robots.split(",") for s in a.scenarios.split(",")]
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as ex:
            results = list(ex.map(one, jobs))
    else:
        results = [one(j) for j in jobs]
    print(table(results))


if __name__ == "__main__":
    main()
