"""valgrind memcheck on the compiled tree (cbnb's persistent DAQP workspace) and on the
exported C step, on recorded manipulator MIQPs.

    python benchmarks/valgrind_tree.py [--record-s 15] [--trees hmpc,daqp] [--keep DIR]

1. Records a closed loop of the manipulator (YuMi-left, paper scenario, Python hybrid
   controller), writes every MIQP and recovery MIQP of it (presolved, as the controller
   hands them to cbnb, with the previous step's binaries shifted as the guess) and the
   Python cbnb's verdict and cost to ``miqps.bin``, builds
   ``benchmarks/valgrind_driver.c`` with ``hmpc_tree.c`` and DAQP's sources (``-O1 -g``)
   and runs it under ``valgrind --leak-check=full``: all MIQPs with one persistent
   ``hmpc_tree_memory``, then all without one, each answer compared with Python's.
2. Exports the MIQP step with each tree of ``--trees``, builds its check program with
   ``-O1 -g`` and runs it under memcheck on the recorded steps (the check compares each
   step with the Python controller).

Prints memcheck's ERROR SUMMARY and LEAK SUMMARY lines of each run.  Slow (minutes):
valgrind runs the code some 20 to 50 times slower; not a test.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from toolbox import export
from toolbox.backends import cbnb
from toolbox.backends.native import CSRC, DAQP_FLAGS
from toolbox.export.daqp_source import daqp_source

HERE = Path(__file__).resolve().parent
DEBUG = ["-O1", "-g", "-fno-omit-frame-pointer"]
VALGRIND = ["valgrind", "--leak-check=full", "--show-leak-kinds=definite,indirect",
            "--errors-for-leak-kinds=definite", "--track-origins=yes"]


def _reference(q) -> tuple[int, float]:
    """The Python cbnb's verdict (0 optimal, 1 infeasible, -1 handed to bnb) and cost."""
    sol = cbnb.solve(q)
    search = sol.certificate.search if sol.certificate else ""
    if search.startswith("handed to bnb"):
        return -1, float("nan")
    if sol.status.value == "infeasible":
        return 1, float("nan")
    return (0, float(sol.cost)) if sol.ok else (-1, float("nan"))


def _pack(q, warm) -> bytes:
    status, cost = _reference(q)
    rows = q.meta.get("rows") if q.meta else None
    rows = np.arange(q.m) if rows is None or len(rows) != q.m else np.asarray(rows)
    head = struct.pack("=5i2d", q.n, q.m, q.binary.size, warm is not None, status,
                       float(q.c), cost)
    doubles = [q.H, q.f, q.A.reshape(-1) if q.m else np.zeros(0), q.lbA, q.ubA, q.lbx, q.ubx]
    if warm is not None:
        doubles.append(np.asarray(warm, float))
    body = b"".join(np.ascontiguousarray(a, np.float64).tobytes() for a in doubles)
    ints = [q.binary, q.binary_stage, rows]
    return head + body + b"".join(np.ascontiguousarray(a, np.intc).tobytes() for a in ints)


def dump_miqps(py, rec, path: Path) -> int:
    """The recorded MIQPs and recovery MIQPs (with shifted warm starts) into ``path``."""
    blobs = []
    for mpc, steps in ((py.mpc, rec.step), (py.recovery, rec.recovery)):
        warm = None
        for x0, params, prev in steps:
            q = mpc.miqp(x0, params, prev)
            blobs.append(_pack(q, warm))
            sol = cbnb.solve(q)
            if sol.ok:
                modes = np.asarray(sol.x)[q.binary].reshape(mpc.horizon, -1)
                warm = np.rint(np.vstack([modes[1:], modes[-1:]])).reshape(-1)
    path.write_bytes(struct.pack("i", len(blobs)) + b"".join(blobs))
    return len(blobs)


def build_driver(work: Path) -> Path:
    """``valgrind_driver`` from the driver, hmpc_tree.c and DAQP's sources, -O1 -g."""
    daqp = daqp_source()
    objects = []
    units = [(src, [*DAQP_FLAGS[1:]]) for src in sorted((daqp / "src").glob("*.c"))]
    units += [(CSRC / "hmpc_tree.c", ["-Wall"]), (HERE / "valgrind_driver.c", ["-Wall"])]
    for src, flags in units:
        obj = work / (src.stem + ".o")
        _run(["gcc", *DEBUG, *flags, f"-I{daqp / 'include'}", f"-I{CSRC}", "-c", str(src),
              "-o", str(obj)])
        objects.append(str(obj))
    exe = work / "valgrind_driver"
    _run(["gcc", "-o", str(exe), *objects, "-lm"])
    return exe


def _run(cmd: list[str], cwd: Path | None = None) -> str:
    run = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"`{' '.join(cmd)}` failed:\n{(run.stdout + run.stderr)[-2000:]}")
    return run.stdout + run.stderr


def memcheck(cmd: list[str], cwd: Path) -> str:
    """memcheck's summary lines and the program's own last line."""
    run = subprocess.run(VALGRIND + cmd, cwd=cwd, capture_output=True, text=True)
    keep = [ln for ln in run.stderr.splitlines()
            if re.search(r"ERROR SUMMARY|definitely lost|indirectly lost|possibly lost|"
                         r"still reachable|All heap blocks|in use at exit|Invalid|"
                         r"uninitialised", ln)]
    own = [ln for ln in run.stdout.splitlines() if ln.strip()][-2:] + \
        [ln for ln in run.stderr.splitlines() if ln.strip() and not ln.startswith("==")][-3:]
    return "\n".join([*own, *keep, f"(exit status {run.returncode})"])


def exported_check(py, rec, tree: str, work: Path) -> Path:
    """The MIQP step exported with ``tree`` into ``work``, its check program built -O1 -g."""
    out = work / f"export-{tree}"
    export.generate(py.mpc, out, "manipulator", params=rec.step[0][1],
                    test_cases=rec.step, tree=tree)
    cflags = " ".join([*DEBUG, "-fPIC", "-Wall", "-Idaqp/include"])
    _run(["make", "-j2", f"CFLAGS={cflags}", "manipulator_check"], cwd=out)
    return out


def main(argv: list[str] | None = None) -> int:
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run
    from robots import load_robot
    from robots.human import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record-s", type=float, default=15.0)
    ap.add_argument("--trees", default=",".join(export.TREES))
    ap.add_argument("--keep", default=None, help="work folder to keep (default: a temp one)")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind not found on PATH (Debian: apt-get install valgrind)")
    print(f"load average before: {os.getloadavg()}")
    robot = load_robot("yumi_left")
    rec, _ = record_run(robot, load_scenario("paper"), t_max=args.record_s)
    py = HybridController(robot)
    tmp = None if args.keep else tempfile.TemporaryDirectory()
    work = Path(args.keep or tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    count = dump_miqps(py, rec, work / "miqps.bin")
    print(f"{count} MIQPs ({len(rec.step)} steps, {len(rec.recovery)} recovery) "
          f"of a {args.record_s} s closed loop")
    exe = build_driver(work)
    print("== compiled tree (cbnb's core), persistent memory then none ==")
    print(memcheck([str(exe), "miqps.bin"], work))
    for tree in [t for t in args.trees.split(",") if t]:
        folder = exported_check(py, rec, tree, work)
        print(f"== exported MIQP step, tree={tree}: check program on {len(rec.step)} "
              "recorded steps ==")
        print(memcheck(["./manipulator_check", "testvectors.txt"], folder))
    print(f"load average after: {os.getloadavg()}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
