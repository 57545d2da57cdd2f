"""Summary of a sweep run under the shield (``hmpc sweep ... --set shield=true``).

    python benchmarks/shield_sweep.py results/shield_full [results/shield_fast ...]

Per controller: records, runs with a contact while the robot moves (and their steps),
runs with a contact at rest, completion, median task time, shield interventions (mean per
run, and runs with any), the per-run p99 of the shield's check (median over runs); then
the hybrid's task time against ``scaling`` (the paper's [3]) and ``ssm`` on the runs both
completed (median ratio, and the fraction of runs at most 0.85), and the goal of issue 13
(hybrid <= 0.85 x [3]'s time, 0 moving contacts, fewer interventions than any other
controller) as measured.  Markdown on stdout.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def load(folder: Path) -> dict[str, dict[int, dict]]:
    out: dict[str, dict[int, dict]] = defaultdict(dict)
    for f in sorted((folder / "records").glob("*.json")):
        r = json.loads(f.read_text())
        out[r["controller"]][int(r["run"])] = r
    return out


def _median(xs):
    return float(np.median(xs)) if len(xs) else float("nan")


def table(recs: dict[str, dict[int, dict]]) -> list[str]:
    lines = ["| controller | records | robots (Y/P/U) | moving contact: runs (steps) | at-rest "
             "contact runs | completed | task time median (s) | interventions: mean "
             "(runs with any) | check p99 ms (median of runs) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c, by_run in recs.items():
        rs = list(by_run.values())
        robots = [sum(r["robot"].startswith(p) for r in rs) for p in ("yumi", "panda", "ur5")]
        moving = [r["contacts_moving"] for r in rs]
        times = [r["task_time_s"] for r in rs if r["completed"]]
        inter = [r.get("shield_interventions") or 0 for r in rs]
        p99 = [r["shield_check_ms"]["p99"] for r in rs if r.get("shield_check_ms")]
        lines.append(
            f"| {c} | {len(rs)} | {'/'.join(map(str, robots))} | "
            f"{sum(m > 0 for m in moving)} ({sum(moving)}) | "
            f"{sum(r['contacts_at_rest'] > 0 for r in rs)} | "
            f"{100 * len(times) / len(rs):.0f} % | {_median(times):.2f} | "
            f"{np.mean(inter):.1f} ({sum(i > 0 for i in inter)}) | {_median(p99):.2f} |")
    return lines


def ratios(recs, a="hybrid", refs=("scaling", "ssm", "one_step")) -> list[str]:
    lines = []
    for b in refs:
        if a not in recs or b not in recs:
            continue
        both = [(recs[a][i]["task_time_s"], recs[b][i]["task_time_s"]) for i in recs[a]
                if i in recs[b] and recs[a][i]["completed"] and recs[b][i]["completed"]]
        if not both:
            continue
        r = np.array([x / y for x, y in both])
        lines.append(f"- {a} / {b} task time on the {len(r)} runs both completed: median "
                     f"{np.median(r):.3f} (min {r.min():.2f}, max {r.max():.2f}); "
                     f"at most 0.85 in {100 * np.mean(r <= 0.85):.0f} %, faster in "
                     f"{100 * np.mean(r < 1):.0f} %")
    return lines


def operator(recs) -> list[str]:
    """The person's peak measured speed against the assumed bound, over one controller's
    records (the same operators for every controller)."""
    for c, by_run in recs.items():
        ratio = [r["human_speed_ratio_max"] for r in by_run.values()
                 if r.get("human_speed_ratio_max") is not None]
        if ratio:
            r = np.array(ratio)
            return [f"- operator ({c}'s records): peak speed / bound median {np.median(r):.2f}, "
                    f"p5 {np.percentile(r, 5):.2f}, p95 {np.percentile(r, 95):.2f}; above the "
                    f"bound in {int(np.sum(r > 1 + 1e-6))} of {len(r)} runs"]
    return []


def goal(recs) -> list[str]:
    if "hybrid" not in recs or "scaling" not in recs:
        return []
    h = recs["hybrid"]
    moving = sum(r["contacts_moving"] for r in h.values())
    mean_i = {c: np.mean([r.get("shield_interventions") or 0 for r in v.values()])
              for c, v in recs.items()}
    fewer = all(mean_i["hybrid"] < m for c, m in mean_i.items() if c != "hybrid")
    both = [h[i]["task_time_s"] / recs["scaling"][i]["task_time_s"] for i in h
            if i in recs["scaling"] and h[i]["completed"] and recs["scaling"][i]["completed"]]
    med = float(np.median(both)) if both else float("nan")
    return [f"- goal (hybrid <= 0.85 x scaling, 0 moving contacts, fewest interventions): "
            f"median ratio {med:.3f} -> {'met' if med <= 0.85 else 'not met'}; hybrid moving "
            f"contacts {moving}; hybrid interventions per run {mean_i['hybrid']:.1f} against "
            + ", ".join(f"{c} {m:.1f}" for c, m in mean_i.items() if c != "hybrid")
            + f" -> {'fewest' if fewer else 'not the fewest'}"]


def main(argv=None) -> None:
    for folder in map(Path, argv if argv is not None else sys.argv[1:]):
        recs = load(folder)
        print(f"\n### {folder}\n")
        print("\n".join(table(recs)))
        print()
        print("\n".join(operator(recs) + ratios(recs) + goal(recs)))


if __name__ == "__main__":
    main()
