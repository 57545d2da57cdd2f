"""Mutation testing of the manipulator's safety net: which mutations survive the tests.

    python benchmarks/mutation.py [--jobs 2] [--only NAME,...] [--tests FILE ...]
        [--json results/mutation.json]

Each mutation of :data:`MUTATIONS` changes one line of ``problems/manipulator/`` (the
controller and the study's guard and audit) the way a plausible bug would: a sign, a
margin, a bound, a branch that is never taken.  For each, a copy of the repository gets
the mutation and runs the safety tests (default :data:`TESTS`, stopping at the first
failure); a mutation that no test notices *survives*.  The table printed at the end says
which test killed each mutation, and lists the survivors, first those marked
safety-relevant (target: none).

The copy (``git ls-files``, tracked and untracked-but-not-ignored files) is made once per
job in a temporary folder, with ``PYTHONPATH`` pointing at it, so the working tree is
never touched.  A mutation whose text is not found exactly once is reported as stale
(the code moved: update the list).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the tests run against each mutation
TESTS = ("tests/test_faults.py", "tests/test_audit.py", "tests/test_fast_audit.py",
         "tests/test_safety_rows.py",
         "tests/test_manipulator.py", "tests/test_bad_inputs.py", "tests/test_validation.py")


@dataclass(frozen=True)
class Mutation:
    """One plausible bug: ``old`` (found exactly once in ``path``) becomes ``new``."""

    name: str
    path: str
    old: str
    new: str
    what: str
    safety: bool = True


M = "problems/manipulator/"
MUTATIONS = (
    # --- the safety rows (eq. 2, 3)
    Mutation("margin_sign", M + "safety.py", "H[: len(pairs)] = d[i, j] - cfg.d_min",
             "H[: len(pairs)] = d[i, j] + cfg.d_min", "clearance margin added, not kept"),
    Mutation("one_row", M + "safety.py", "< cfg.pair_cutoff][: cfg.max_pairs]",
             "< cfg.pair_cutoff][:1]", "only the closest pair gets a row"),
    Mutation("normal_flipped", M + "safety.py",
             'E[: len(pairs)] = np.einsum("pk,pkn->pn", dist.normal[i, j], Jp[i, j])',
             'E[: len(pairs)] = -np.einsum("pk,pkn->pn", dist.normal[i, j], Jp[i, j])',
             "rows point away from the person"),
    Mutation("jacobian_end", M + "safety.py",
             "return (1.0 - s) * geo.J0[:, None] + s * geo.J1[:, None]",
             "return geo.J0[:, None] + 0.0 * s", "the Jacobian of a capsule's start point"),
    Mutation("safety_constraint_loose", M + "hybrid_model.py",
             's.constraint(E @ (q_next - q_now), ub=H, name="safety")',
             's.constraint(E @ (q_next - q_now), ub=2.0 * H, name="safety")',
             "the MIQP's safety rows allow twice the clearance"),
    Mutation("nominal_check_loose", M + "hybrid_model.py",
             "if np.any(E @ dq > H[h] + 1e-12):", "if np.any(E @ dq > H[h] + 1.0):",
             "the nominal sequence judged safe a metre too early"),
    # --- swept volumes and the person's bounds
    Mutation("no_speed_enlargement", M + "command.py",
             "return np.maximum(human.v_max, speed * 1.05), True",
             "return human.v_max, True", "volumes not enlarged for a too fast person"),
    Mutation("one_step_volumes", M + "controllers.py",
             "swept, too_fast = swept_volumes(human, c.horizon_s, allow_shift=not "
             "stagewise)",
             "swept, too_fast = swept_volumes(human, c.Ts, allow_shift=not "
             "stagewise)", "the hybrid's volumes cover one step, not the horizon"),
    # --- the hybrid's fallback chain
    Mutation("recovery_never", M + "controllers.py",
             "            if rec.status is Status.OPTIMAL:",
             "            if False:", "the recovery MIQP is never used"),
    Mutation("evasive_failure_coasts", M + "controllers.py",
             'return Command(u if ok else self.brake(qd), "fallback"',
             'return Command(u, "fallback"', "a failed evasive QP coasts instead of braking"),
    Mutation("incumbent_not_flagged", M + "controllers.py",
             "return _mpc_command(sol, params, sol.solve_time_s, True, info)",
             "return _mpc_command(sol, params, sol.solve_time_s, False, info)",
             "an over-budget incumbent not logged as a fallback", safety=False),
    # --- one_step and SSM
    Mutation("one_step_never_avoids", M + "controllers.py",
             "if nominal_is_safe(q, qd, u_nom[None], rows.E, rows.H, c.Ts):   # one step",
             "if True:   # one step", "one_step never leaves its nominal trajectory"),
    Mutation("one_step_failure_nominal", M + "controllers.py",
             'return Command(self.brake(qd), "avoidance", dt, True, info)',
             'return Command(u_nom, "avoidance", dt, True, info)',
             "a failed avoidance QP applies the nominal command"),
    Mutation("ssm_no_stop", M + "controllers.py",
             "if sep <= iso.protective_distance(0.0):", "if sep <= 0.0:",
             "SSM stops only at contact"),
    # --- braking
    Mutation("half_braking", M + "trajectory.py",
             "return -np.sign(qd) * np.minimum(np.asarray(a_max, float), np.abs(qd) / Ts)",
             "return -np.sign(qd) * 0.5 * np.minimum(np.asarray(a_max, float), np.abs(qd) / Ts)",
             "braking at half the deceleration"),
    Mutation("braking_sign", M + "trajectory.py",
             "return -np.sign(qd) * np.minimum(np.asarray(a_max, float), np.abs(qd) / Ts)",
             "return np.sign(qd) * np.minimum(np.asarray(a_max, float), np.abs(qd) / Ts)",
             "braking accelerates"),
    # --- the one-step evasive QP
    Mutation("cheap_slack", M + "avoidance.py", "RHO = 1e4", "RHO = 1e-4",
             "the evasive QP's safety rows are nearly free to break"),
    Mutation("evasive_rows_loose", M + "avoidance.py",
             "ub = ca.vertcat(Hr - ca.mtimes(E, Ts * qd), v_max - qd, q_hi - q_free)",
             "ub = ca.vertcat(Hr + ca.mtimes(E, Ts * qd), v_max - qd, q_hi - q_free)",
             "the evasive QP ignores the current speed towards the person"),
    # --- the settings
    Mutation("no_margin", M + "config.py", "d_min: float = 0.05", "d_min: float = 0.0",
             "no clearance to the swept volumes by default"),
    # --- the guard
    Mutation("hold_no_growth", M + "study/faults.py",
             "return replace(last, radii=last.radii + grow)",
             "return replace(last, radii=last.radii)", "a held measurement is not grown"),
    Mutation("hold_no_velocity_term", M + "study/faults.py",
             "grow = np.maximum(r0, r1) + last.a_max * elapsed * horizon",
             "grow = np.maximum(r0, r1)", "the held velocity's uncertainty ignored"),
    Mutation("hold_forever", M + "study/faults.py",
             "if self._last is None or t - self._last_t > self.spec.max_hold_s + 1e-9:",
             "if self._last is None or t - self._last_t > 1e9:",
             "a lost measurement is held forever, never braking"),
    Mutation("nan_passes", M + "study/faults.py", "if not np.isfinite(cmd.u).all():",
             "if False:", "a non-finite command reaches the drives"),
    Mutation("jump_unlogged", M + "study/faults.py", "if (moved > allowed).any():",
             "if False:", "a jumping measurement is not logged", safety=False),
    # --- the audit (the instrument every safety test reads)
    Mutation("audit_one_instant", M + "study/audit.py",
             "    return float((axis - audit.radii[None, :, None]",
             "    return float((axis[:1] - audit.radii[None, :, None]",
             "distances checked at the start of each step only"),
    Mutation("audit_rest_threshold", M + "study/audit.py", "REST_SPEED_MPS = 0.01",
             "REST_SPEED_MPS = 1.0", "a moving arm counted as at rest"),
    Mutation("audit_contact_depth", M + "study/run.py",
             '"contacts": int(np.sum(dist <= 0.0)),', '"contacts": int(np.sum(dist <= -0.01)),',
             "touches shallower than 1 cm not counted"),
    Mutation("audit_energy_zero", M + "study/audit.py",
             "approach, 0.5 * mu * towards ** 2, h.names[b]))",
             "approach, 0.0 * mu * towards ** 2, h.names[b]))",
             "no energy reported at a contact"),
)


@dataclass
class Result:
    """Outcome of one mutation: killed (by which test), survived, or stale."""

    name: str
    outcome: str
    killer: str
    seconds: float
    safety: bool
    what: str


def _copy_tree(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout
    for rel in files.splitlines():
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def _first_failure(junit: Path) -> str:
    try:
        root = ET.parse(junit).getroot()
    except (OSError, ET.ParseError):
        return "?"
    for case in root.iter("testcase"):
        if any(child.tag in ("failure", "error") for child in case):
            return f"{Path(case.get('classname', '').replace('.', '/')).name}::{case.get('name')}"
    return "?"


def run_mutation(m: Mutation, tree: Path, tests: list[str]) -> Result:
    """Apply ``m`` in ``tree``, run ``tests`` there, restore the file."""
    path = tree / m.path
    text = path.read_text()
    if text.count(m.old) != 1:
        return Result(m.name, "stale", f"text found {text.count(m.old)} times", 0.0, m.safety,
                      m.what)
    path.write_text(text.replace(m.old, m.new))
    junit = tree / f".junit_{m.name}.xml"
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                               "no:cacheprovider", f"--junitxml={junit}", *tests],
                              cwd=tree, env=env, capture_output=True, text=True, timeout=1800)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        code = -1
    finally:
        path.write_text(text)
    seconds = time.perf_counter() - t0
    if code == 0:
        return Result(m.name, "survived", "", seconds, m.safety, m.what)
    killer = "timeout" if code == -1 else _first_failure(junit)
    return Result(m.name, "killed", killer, seconds, m.safety, m.what)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=1, help="mutations tested at once")
    ap.add_argument("--only", default="", help="comma-separated mutation names")
    ap.add_argument("--tests", nargs="*", default=list(TESTS), help="test files to run")
    ap.add_argument("--json", default=None, help="also write the results there")
    args = ap.parse_args()
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only.split(",")]
    print(f"{len(chosen)} mutations, tests: {' '.join(args.tests)}; load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores", flush=True)
    with tempfile.TemporaryDirectory(prefix="hmpc-mutation-") as tmp:
        trees = []
        for j in range(max(1, args.jobs)):
            tree = Path(tmp) / f"tree{j}"
            _copy_tree(tree)
            trees.append(tree)
        free = list(trees)

        def job(m: Mutation) -> Result:
            tree = free.pop()
            try:
                res = run_mutation(m, tree, args.tests)
            finally:
                free.append(tree)
            print(f"  {res.name:26s} {res.outcome:8s} {res.seconds:6.1f} s  {res.killer}",
                  flush=True)
            return res

        with ThreadPoolExecutor(max_workers=len(trees)) as pool:
            results = list(pool.map(job, chosen))
    print("\n| mutation | what | safety | outcome | killed by |\n|---|---|---|---|---|")
    for r in results:
        print(f"| {r.name} | {r.what} | {'yes' if r.safety else 'no'} | {r.outcome} | "
              f"{r.killer or '-'} |")
    survivors = [r for r in results if r.outcome == "survived"]
    safety = [r.name for r in survivors if r.safety]
    print(f"\nsurvivors: {len(survivors)} of {len(results)}; safety-relevant: "
          f"{', '.join(safety) or 'none'}; others: "
          f"{', '.join(r.name for r in survivors if not r.safety) or 'none'}; stale: "
          f"{', '.join(r.name for r in results if r.outcome == 'stale') or 'none'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps([asdict(r) for r in results], indent=2))


if __name__ == "__main__":
    main()
