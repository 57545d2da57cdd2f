"""The aggregate report of a sweep: per controller, and the hybrid against the controllers
it is compared with (:data:`REFERENCES`).

Per controller: runs, contacts (steps and runs with any; steps with the robot moving and
at rest, the largest robot speed and energy at a contact: the ISO/TS 15066 audit of
:mod:`.audit`), the distribution of the minimum true distance, time below the ISO/TS
15066 protective separation distance S_p, task completion rate, fallbacks, the per-run
step time p99, and the faults logged.  Per scenario, the task time ratio hybrid /
reference (``scaling``, ``one_step``) where both completed, and the fraction of those
runs where the hybrid was faster.  Written as ``report.json``, ``report.md`` and the
figures ``min_distance.png``,
``task_time_ratio.png``, ``step_time_p99.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .records import read_records, write_atomic

__all__ = ["aggregate", "write_report", "markdown"]


def _q(values, qs=(0, 1, 5, 50, 95, 100)) -> dict:
    a = np.asarray([v for v in values if v is not None], float)
    return {("min" if q == 0 else "max" if q == 100 else f"p{q}"):
            (float(np.percentile(a, q)) if a.size else None) for q in qs}


def _per_controller(recs: list[dict]) -> dict:
    contacts = np.array([r["contacts"] for r in recs])
    below = [r["time_below_sp_s"] for r in recs]
    p99 = [r["step_time_ms"]["p99"] for r in recs]
    faults: dict[str, int] = {}
    for r in recs:
        for k, v in (r.get("faults") or {}).items():
            faults[k] = faults.get(k, 0) + int(v)
    completed = [r for r in recs if r["completed"]]
    return {
        "runs": len(recs),
        "contact_steps": int(contacts.sum()),
        "runs_with_contact": int(np.sum(contacts > 0)),
        "contact_runs": [r["run"] for r in recs if r["contacts"] > 0],
        **_contact_audit(recs),
        "min_distance_m": _q([r["min_distance_m"] for r in recs]),
        "time_below_sp_s": {"mean": float(np.mean(below)), "max": float(np.max(below)),
                            "runs_below": int(np.sum(np.asarray(below) > 0))},
        "completion_rate": len(completed) / len(recs),
        "task_time_s": _q([r["task_time_s"] for r in completed], (0, 50, 100)),
        "fallbacks": {"total": int(sum(r["fallbacks"] for r in recs)),
                      "runs_with_fallback": int(sum(r["fallbacks"] > 0 for r in recs)),
                      "kinds": _fallback_kinds(recs)},
        "step_time_p99_ms": _q(p99, (50, 95, 100)),
        "faults": dict(sorted(faults.items())),
        "human_speed_ratio_max": _q([r.get("human_speed_ratio_max") for r in recs],
                                    (50, 100)),
    }


def _largest(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(max(vals)) if vals else None


def _contact_audit(recs: list[dict]) -> dict:
    """The ISO/TS 15066 distinction summed over runs (None where the records predate
    it)."""
    if any("contacts_moving" not in r for r in recs):
        return {"contact_steps_moving": None, "contact_steps_at_rest": None,
                "runs_with_moving_contact": None, "moving_contact_runs": None,
                "contact_robot_speed_max_mps": None, "contact_energy_max_j": None,
                "runs_with_initial_contact": None}
    return {
        "contact_steps_moving": int(sum(r["contacts_moving"] for r in recs)),
        "contact_steps_at_rest": int(sum(r["contacts_at_rest"] for r in recs)),
        "runs_with_moving_contact": int(sum(r["contacts_moving"] > 0 for r in recs)),
        "moving_contact_runs": [r["run"] for r in recs if r["contacts_moving"] > 0],
        "contact_robot_speed_max_mps": _largest(r["contact_robot_speed_max_mps"]
                                                for r in recs),
        "contact_energy_max_j": _largest(r["contact_energy_max_j"] for r in recs),
        "runs_with_initial_contact": int(sum(bool(r.get("initial_contact")) for r in recs)),
    }


#: the controllers the hybrid's task time is compared with, when the sweep ran them: the
#: paper's reference [3] read as trajectory scaling, and the hybrid one step ahead
REFERENCES = ("scaling", "one_step")


def _ratios(by: dict[str, dict[int, dict]], reference: str) -> dict | None:
    """Task time hybrid / ``reference`` over the runs both completed."""
    if "hybrid" not in by or reference not in by:
        return None
    hyb, ref = by["hybrid"], by[reference]
    common = sorted(set(hyb) & set(ref))
    both = [i for i in common if hyb[i]["completed"] and ref[i]["completed"]]
    ratio = {i: hyb[i]["task_time_s"] / ref[i]["task_time_s"] for i in both}
    vals = np.array(list(ratio.values()))
    return {
        "reference": reference,
        "runs_compared": len(common),
        "both_completed": len(both),
        "only_hybrid_completed": sum(1 for i in common if hyb[i]["completed"]
                                     and not ref[i]["completed"]),
        "only_reference_completed": sum(1 for i in common if ref[i]["completed"]
                                        and not hyb[i]["completed"]),
        "hybrid_faster_fraction": float(np.mean(vals < 1.0)) if vals.size else None,
        "hybrid_not_slower_fraction": float(np.mean(vals <= 1.0 + 1e-9)) if vals.size else None,
        "ratio": _q(vals, (0, 5, 50, 95, 100)),
        "per_run": {str(i): ratio[i] for i in both},
    }


def aggregate(records: list[dict], settings: dict | None = None) -> dict:
    """The report's numbers from sweep records (see the module notes)."""
    by: dict[str, dict[int, dict]] = {}
    for r in records:
        by.setdefault(r["controller"], {})[r["run"]] = r
    return {
        "settings": settings,
        "records": len(records),
        "controllers": {c: _per_controller(list(rs.values())) for c, rs in by.items()},
        "task_time_ratios": {f"hybrid/{ref}": r for ref in REFERENCES
                             if (r := _ratios(by, ref)) is not None},
    }


def _fallback_kinds(recs: list[dict]) -> dict:
    """Fallback steps per kind over the records (records written before the kinds were
    counted have none: ``"unknown"`` holds their fallbacks, so the kinds sum to the
    total)."""
    kinds: dict[str, int] = {}
    for r in recs:
        per = r.get("fallback_kinds")
        if per is None:
            per = {"unknown": r["fallbacks"]} if r["fallbacks"] else {}
        for k, v in per.items():
            kinds[k] = kinds.get(k, 0) + int(v)
    return dict(sorted(kinds.items()))


def _fmt(x, spec=".3f") -> str:
    return "-" if x is None else format(x, spec)


def markdown(report: dict) -> str:
    """The report as markdown tables."""
    lines = [f"Sweep report: {report['records']} records.", "",
             "| controller | runs | runs with contact (steps) | contact steps moving / at "
             "rest (runs moving) | at contact: robot speed max m/s, energy max J | min "
             "distance m: min / p5 / median | time below S_p s: mean / max | completed | "
             "fallbacks (runs) | step p99 ms: median / max | faults |", "|" + "---|" * 11]
    for c, s in report["controllers"].items():
        d, b, p = s["min_distance_m"], s["time_below_sp_s"], s["step_time_p99_ms"]
        faults = ", ".join(f"{k} {v}" for k, v in s["faults"].items()) or "-"
        moving = "-" if s["contact_steps_moving"] is None else (
            f"{s['contact_steps_moving']} / {s['contact_steps_at_rest']} "
            f"({s['runs_with_moving_contact']})")
        at = f"{_fmt(s['contact_robot_speed_max_mps'])}, {_fmt(s['contact_energy_max_j'])}"
        lines.append(
            f"| {c} | {s['runs']} | {s['runs_with_contact']} ({s['contact_steps']}) | "
            f"{moving} | {at} | "
            f"{_fmt(d['min'])} / {_fmt(d['p5'])} / {_fmt(d['p50'])} | {b['mean']:.2f} / "
            f"{b['max']:.2f} | {s['completion_rate']:.1%} | {s['fallbacks']['total']} "
            f"({s['fallbacks']['runs_with_fallback']}) | {_fmt(p['p50'], '.2f')} / "
            f"{_fmt(p['max'], '.2f')} | {faults} |")
    for c, s in report["controllers"].items():
        kinds = s["fallbacks"].get("kinds")
        if kinds:
            lines += ["", f"Fallback steps of {c} by kind: "
                      + ", ".join(f"{k} {v}" for k, v in kinds.items())
                      + " (recovery: the recovery MIQP's answer; incumbent: a time-limited "
                      "MIQP's; evasive: the one-step evasive correction; braking: a braking "
                      "stop)."]
    for pair, r in report["task_time_ratios"].items():
        q = r["ratio"]
        lines += ["", f"Task time {pair}, runs where both completed: "
                  f"{r['both_completed']} of {r['runs_compared']}; hybrid faster in "
                  f"{_fmt(r['hybrid_faster_fraction'], '.1%')}; ratio min / p5 / median / p95 "
                  f"/ max {_fmt(q['min'])} / {_fmt(q['p5'])} / {_fmt(q['p50'])} / "
                  f"{_fmt(q['p95'])} / {_fmt(q['max'])}; only the hybrid completed "
                  f"{r['only_hybrid_completed']}, only {r['reference']} "
                  f"{r['only_reference_completed']}."]
    return "\n".join(lines) + "\n"


def _figures(out: Path, records: list[dict], report: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["controller"], []).append(r)
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, rs in by.items():
        ax.hist([r["min_distance_m"] for r in rs], bins=30, histtype="step", label=c)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("minimum true robot-human distance over the run (m)")
    ax.set_ylabel("runs")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "min_distance.png", dpi=120)
    plt.close(fig)
    names.append("min_distance.png")
    ratios = {pair: r for pair, r in report["task_time_ratios"].items() if r["per_run"]}
    if ratios:
        fig, ax = plt.subplots(figsize=(7, 4))
        for pair, r in ratios.items():
            ax.hist(list(r["per_run"].values()), bins=30, histtype="step", label=pair)
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_xlabel("task time ratio (same scenario)")
        ax.set_ylabel("runs")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "task_time_ratio.png", dpi=120)
        plt.close(fig)
        names.append("task_time_ratio.png")
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = list(by)
    ax.boxplot([[r["step_time_ms"]["p99"] for r in by[c]] for c in labels])
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.set_ylabel("per-run step time p99 (ms)")
    fig.tight_layout()
    fig.savefig(out / "step_time_p99.png", dpi=120)
    plt.close(fig)
    names.append("step_time_p99.png")
    return names


def write_report(out: Path) -> dict:
    """Aggregate the records in ``out`` and write report.json, report.md and figures.

    Returns the report, with its markdown under ``"markdown"`` (not in report.json).
    """
    from toolbox.errors import ModelError

    out = Path(out)
    settings_path = out / "sweep.json"
    settings = json.loads(settings_path.read_text()) if settings_path.exists() else None
    records = read_records(out)
    if settings:        # a sweep resumed with fewer --runs reports only those runs
        records = [r for r in records if r["run"] < settings["runs"]
                   and r["controller"] in settings["controllers"]]
    if not records:
        raise ModelError(f"{out}/records holds no readable record: nothing to report")
    report = aggregate(records, settings)
    report["figures"] = _figures(out, records, report)
    write_atomic(out / "report.json", json.dumps(report, indent=2))
    md = markdown(report)
    write_atomic(out / "report.md", md)
    return {**report, "markdown": md}
