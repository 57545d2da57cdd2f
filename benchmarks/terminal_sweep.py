"""The shielded hybrid with and without the braking terminal row on the same random
operators, against ``scaling`` and ``ssm`` (docs/reproduction.md, "The hybrid with the
braking terminal row").

    python benchmarks/terminal_sweep.py WITH_ROW WITHOUT_ROW REFERENCES
        [--labels "terminal row" "single volume"] [--note "before the memory fix"]

Three sweep folders (``hmpc sweep`` outputs): the hybrid with a row (by default
``braking_terminal=true``; ``--labels`` names the two hybrids, e.g. "first-step row"),
the hybrid without, and a sweep with ``scaling`` and ``ssm`` records of the same seeds
(and, if present, its own hybrid records, shown as a fourth row with ``--note``).  Only
runs present in the first two are compared.  Prints a Markdown table and the task time
ratios.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np


def records(folder: Path, controller: str) -> dict[int, dict]:
    out = {}
    for f in sorted((folder / "records").glob(f"*_{controller}.json")):
        r = json.loads(f.read_text())
        out[r["run"]] = r
    return out


def row(name: str, recs: list[dict], mpc: bool) -> str:
    done = [r for r in recs if r["completed"]]
    t = f"{np.median([r['task_time_s'] for r in done]):.2f}" if done else "-"
    inter = [r["shield_interventions"] for r in recs]
    cells = [name, str(len(recs)), str(sum(r["contacts_moving"] > 0 for r in recs)),
             str(sum(r["contacts_at_rest"] > 0 for r in recs)), str(len(done)), t,
             f"{np.mean(inter):.1f} ({sum(i > 0 for i in inter)})"]
    if mpc:
        cells += [f"{np.mean([r['fallbacks'] for r in recs]):.1f}",
                  f"{np.median([r['solve_time_ms']['median'] for r in recs]):.2f} / "
                  f"{np.median([r['solve_time_ms']['p99'] for r in recs]):.2f}"]
    else:
        cells += ["-", "-"]
    return "| " + " | ".join(cells) + " |"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs=3, type=Path)
    ap.add_argument("--labels", nargs=2, default=["terminal row", "single volume"])
    ap.add_argument("--note", default="before the memory fix")
    args = ap.parse_args(argv)
    a, (lt, lf) = args.folders, args.labels
    st, sf = lt.split()[0], lf.split()[0]
    T, F = records(a[0], "hybrid"), records(a[1], "hybrid")
    H0, S, M = (records(a[2], c) for c in ("hybrid", "scaling", "ssm"))
    runs = sorted(set(T) & set(F))
    robots = Counter(T[i]["robot"] for i in runs)
    print(f"{len(runs)} paired runs ({', '.join(f'{n} {r}' for r, n in robots.items())})\n")
    print("| controller, shield | runs | moving contact runs | at-rest contact runs | "
          "completed | task time median (s) | interventions per run (runs with any) | "
          "fallbacks per run | MIQP solve ms median / p99 (medians over runs) |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(row(f"hybrid, {lt}", [T[i] for i in runs], True))
    print(row(f"hybrid, {lf}", [F[i] for i in runs], True))
    if H0 and a[2].resolve() != a[1].resolve():
        note = f", {args.note}" if args.note else ""
        print(row(f"hybrid, {lf} ({a[2].name}{note})",
                  [H0[i] for i in runs if i in H0], True))
    for name, R in (("scaling", S), ("ssm", M)):
        print(row(f"{name} ({a[2].name})", [R[i] for i in runs if i in R], False))
    print()
    for x, y, name in ((T, S, f"{st} / scaling"), (F, S, f"{sf} / scaling"),
                       (T, M, f"{st} / ssm"), (F, M, f"{sf} / ssm"),
                       (T, F, f"{st} / {sf}")):
        rat = [x[i]["task_time_s"] / y[i]["task_time_s"] for i in runs
               if i in y and x[i]["completed"] and y[i]["completed"]]
        if rat:
            print(f"- {name}: median {np.median(rat):.2f} over the {len(rat)} runs both "
                  f"completed; at most 0.85 in {sum(r <= 0.85 for r in rat)}")
    fewer = sum(T[i]["shield_interventions"] < F[i]["shield_interventions"] for i in runs)
    more = sum(T[i]["shield_interventions"] > F[i]["shield_interventions"] for i in runs)
    print(f"- interventions run by run, {lt} against {lf}: fewer in "
          f"{fewer}, more in {more}, equal in {len(runs) - fewer - more}")


if __name__ == "__main__":
    main()
