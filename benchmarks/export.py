"""The exported C step beside the Python controller, on the same inputs, in one run.

    python benchmarks/export.py [--states 300] [--horizon 5] [--record-s 25]
                                [--repeats 5] [--skip-bm] [--skip-manipulator]

Bemporad-Morari (condensed, ``eliminate=False``) on seeded initial states, and the
manipulator (YuMi-left, the controller's own problem with the product-factor
elimination) on the steps recorded from a closed loop of the paper scenario.  For each:
the C step timed inside C by the check program (``<name>_check testvectors.txt R``:
once per input, and the best of ``R`` runs per input, which removes most of the
scheduler noise of a shared machine), the C step called through ctypes
(``ExportedController.raw_step``), ``HybridMPC.solve`` in Python, and the Python daqp
backend alone on the same MIQPs.  Prints median, p99 and max, and how many first
inputs agreed (1e-8) or had equal optimal costs (1e-6 rel).  Then the manipulator's
safety rows, q_ev, evasive QP and braking, C beside Python.  The manipulator's export
is cached under ``~/.cache/hmpc/bench`` (rebuilt only when the controller changes).
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from problems import bemporad_morari
from toolbox import export
from toolbox.backends import solve
from toolbox.mpc import HybridMPC


def stats(seconds: list[float]) -> str:
    a = np.asarray(seconds) * 1e3
    return f"median {np.median(a):.3f}  p99 {np.percentile(a, 99):.3f}  max {a.max():.3f} ms"


def c_times(folder: Path, name: str, repeats: int) -> list[str]:
    """The check program's own timing lines (once per input, then best of ``repeats``)."""
    lines = []
    for r in (1, repeats):
        t = export.check_times(folder, name, r)
        label = "once per input" if r == 1 else f"best of {r} per input"
        lines.append(f"C step inside C ({label}):".ljust(42) +
                     f"median {t.median_us / 1e3:.3f}  p99 {t.p99_us / 1e3:.3f}  "
                     f"max {t.max_us / 1e3:.3f} ms  [matched {t.matched} of {t.total}]")
    return lines


def compare(mpc, ctrl, cases) -> tuple[list, list, list, int, int]:
    """Times of the C step (ctypes), HybridMPC.solve and the backend alone; agreement."""
    t_c, t_py, t_be, agree, both = [], [], [], 0, 0
    for x0, params, prev in cases:
        pvec = mpc.parameter_vector(x0, params, prev)
        t0 = time.perf_counter()
        u, _, cost = ctrl.raw_step(x0, pvec[len(x0):])
        t_c.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sol = mpc.solve(x0, params, previous=prev)
        t_py.append(time.perf_counter() - t0)
        q = mpc.miqp(x0, params, prev)
        t0 = time.perf_counter()
        solve(q, "daqp")
        t_be.append(time.perf_counter() - t0)
        if sol.ok:
            both += 1
            if ctrl.status == 0 and (np.allclose(u, mpc.first_input(sol), atol=1e-8, rtol=0)
                                     or abs(cost - sol.cost) <= 1e-6 * max(1.0, abs(sol.cost))):
                agree += 1
    return t_c, t_py, t_be, agree, both


def report(title: str, folder: Path, name: str, mpc, cases, repeats: int) -> None:
    ctrl = export.load(folder)
    t_c, t_py, t_be, agree, both = compare(mpc, ctrl, cases)
    print(title)
    for line in c_times(folder, name, repeats):
        print(line)
    print(f"{'C step through ctypes:':42s}{stats(t_c)}")
    print(f"{'HybridMPC.solve (Python):':42s}{stats(t_py)}")
    print(f"{'Python daqp backend alone:':42s}{stats(t_be)}")
    print(f"agreement where Python found a solution: {agree}/{both}")
    print(f"ratio of medians Python solve / C (ctypes): {np.median(t_py) / np.median(t_c):.1f}")
    print()


def bemporad_morari_section(n_states: int, horizon: int, repeats: int) -> None:
    p = bemporad_morari.build(horizon=horizon)
    mpc = HybridMPC(p.system, p.cost, p.horizon, eliminate=False)
    states = np.random.default_rng(0).uniform(-10, 10, (n_states, 2))
    with tempfile.TemporaryDirectory() as tmp:
        export.generate(mpc, tmp, "bm", test_states=states)
        export.build(tmp)
        report(f"Bemporad-Morari N={horizon}, {n_states} states in [-10, 10]^2", Path(tmp),
               "bm", mpc, [(x0, None, None) for x0 in states], repeats)


def manipulator_section(record_s: float, repeats: int) -> None:
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.exported import FOLDERS, NAME
    from problems.manipulator.study.export import export_manipulator, record_run
    from robots import load_robot
    from robots.human import load_scenario
    from toolbox.export.daqp_source import cache_dir

    robot = load_robot("yumi_left")
    rec, _ = record_run(robot, load_scenario("paper"), t_max=record_s)
    out = cache_dir() / "bench" / "manipulator"
    export_manipulator(out, robot, recording=rec, check=False)
    py = HybridController(robot)
    report(f"Manipulator (YuMi-left, paper scenario), MIQP step, {len(rec.step)} recorded "
           "steps", out / FOLDERS["step"], NAME, py.mpc, rec.step, repeats)
    if rec.recovery:
        report(f"Manipulator recovery MIQP, {len(rec.recovery)} recorded steps",
               out / FOLDERS["recovery"], f"{NAME}_recovery", py.recovery, rec.recovery,
               repeats)
    rows = export.load_clearance(out / FOLDERS["rows"])
    from problems.manipulator.config import ControllerConfig
    from problems.manipulator.safety import safety_rows

    cfg = ControllerConfig()
    t_c, t_py = [], []
    for q, S0, S1, SR in rec.rows:
        t0 = time.perf_counter()
        rows.rows(q, S0, S1, SR)
        t_c.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        safety_rows(robot.snapshot(q), S0, S1, SR, cfg)
        t_py.append(time.perf_counter() - t0)
    print(f"Manipulator safety rows, {len(rec.rows)} recorded evaluations")
    run = subprocess.run([f"./{NAME}_rows_check"], cwd=out / FOLDERS["rows"],
                         capture_output=True, text=True)
    print(f"{'C rows inside C (check program):':42s}{run.stdout.strip()}")
    print(f"{'C rows through ctypes:':42s}{stats(t_c)}")
    print(f"{'Python (snapshot + safety_rows):':42s}{stats(t_py)}")
    print()
    parts_section(robot, cfg, rec, out)


def parts_section(robot, cfg, rec, out: Path) -> None:
    """q_ev, the evasive QP and braking: C (check program, ctypes) beside Python."""
    from problems.manipulator.avoidance import one_step_avoidance
    from problems.manipulator.exported import FOLDERS, NAME
    from problems.manipulator.safety import safety_rows
    from problems.manipulator.safety_field import dodge_configuration
    from toolbox.export.clearance import obstacle_array
    from toolbox.export.library import load_library

    dodge = load_library(out / FOLDERS["dodge"])
    fallback = load_library(out / FOLDERS["fallback"])
    times: dict[str, list[float]] = {k: [] for k in ("dodge_c", "dodge_py", "ev_c", "ev_py")}
    worst = {"q_ev": 0.0, "evasive": 0.0}
    for q, qd, q_f, S0, S1, SR in rec.dodge:
        obst = obstacle_array(S0, S1, SR).T
        t0 = time.perf_counter()
        q_ev = dodge.manipulator_dodge(q, qd, q_f, obst)
        times["dodge_c"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        geo = robot.snapshot(q)
        rows = safety_rows(geo, S0, S1, SR, cfg)
        ref = dodge_configuration(q, qd, geo.ee_position, robot.snapshot(q_f).ee_position,
                                  geo.ee_jacobian, geo, rows, robot.q_lower, robot.q_upper,
                                  cfg)
        times["dodge_py"].append(time.perf_counter() - t0)
        worst["q_ev"] = max(worst["q_ev"], float(np.max(np.abs(q_ev - ref))))
        t0 = time.perf_counter()
        u, _ = fallback.manipulator_evasive(q, qd, q_f, rows.E, rows.H)
        times["ev_c"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        u_py, _ = one_step_avoidance(robot, cfg, q, qd, q_f, rows)
        times["ev_py"].append(time.perf_counter() - t0)
        worst["evasive"] = max(worst["evasive"], float(np.max(np.abs(u - u_py))))
    print(f"Manipulator q_ev, evasive QP and braking, {len(rec.dodge)} recorded states")
    for folder, lib in (("dodge", f"{NAME}_dodge"), ("fallback", f"{NAME}_fallback")):
        run = subprocess.run([f"./{lib}_check"], cwd=out / FOLDERS[folder],
                             capture_output=True, text=True)
        for line in run.stdout.strip().splitlines():
            print(f"{'C inside C (check program):':42s}{line}")
    print(f"{'q_ev, C through ctypes:':42s}{stats(times['dodge_c'])}")
    print(f"{'q_ev, Python (snapshot + rows + field):':42s}{stats(times['dodge_py'])}")
    print(f"{'evasive QP, C through ctypes:':42s}{stats(times['ev_c'])}")
    print(f"{'evasive QP, Python (CasADi data, backend):':42s}{stats(times['ev_py'])}")
    print(f"largest difference C - Python: q_ev {worst['q_ev']:.1e} rad, evasive "
          f"{worst['evasive']:.1e} rad/s^2")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", type=int, default=300)
    ap.add_argument("--horizon", type=int, default=5)
    ap.add_argument("--record-s", type=float, default=25.0,
                    help="recorded closed loop of the paper scenario, s (25: the whole task)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-bm", action="store_true")
    ap.add_argument("--skip-manipulator", action="store_true")
    args = ap.parse_args()
    if not args.skip_bm:
        bemporad_morari_section(args.states, args.horizon, args.repeats)
    if not args.skip_manipulator:
        manipulator_section(args.record_s, args.repeats)


if __name__ == "__main__":
    main()
