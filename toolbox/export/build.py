"""Compile an exported folder with the system compiler (``make``, gcc -O3)."""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .errors import ExportError


def build(out_dir: str | Path, *, jobs: int = 2, check: bool = False) -> str:
    """Run ``make`` (and ``make check`` if ``check``) in ``out_dir``; returns the output.

    Raises
    ------
    ExportError
        When gcc or make is missing (install them, e.g. ``apt-get install gcc make``),
        or the build or the check fails (the compiler's messages are included).
    """
    out = Path(out_dir)
    for tool in ("gcc", "make"):
        if shutil.which(tool) is None:
            raise ExportError(f"{tool} not found on PATH: the export builds with the system "
                              f"C compiler; install it (Debian: apt-get install gcc make)")
    if not (out / "Makefile").is_file():
        raise ExportError(f"{out} has no Makefile; run toolbox.export.generate first")
    targets = [["make", f"-j{jobs}", "all"]] + ([["make", "check"]] if check else [])
    log = []
    for cmd in targets:
        run = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
        log.append(run.stdout + run.stderr)
        if run.returncode != 0:
            raise ExportError(f"`{' '.join(cmd)}` failed in {out}:\n"
                              f"{(run.stdout + run.stderr)[-2000:]}")
    return "".join(log)


@dataclass(frozen=True)
class CheckTimes:
    """What an exported folder's check program measured on its test vectors.

    Times are of the whole C step (data evaluation, presolve, branch and bound), in
    microseconds, each vector's best of ``repeats`` calls; ``matched`` of ``total``
    vectors gave the Python controller's status and command (or its optimal cost).
    """

    repeats: int
    median_us: float
    p99_us: float
    max_us: float
    matched: int
    total: int


_TIMES = re.compile(r"median ([\d.]+) us, p99 ([\d.]+) us, max ([\d.]+) us")
_MATCHED = re.compile(r"matched (\d+) of (\d+)")


def check_times(out_dir: str | Path, name: str, repeats: int = 1) -> CheckTimes:
    """Run ``<name>_check testvectors.txt repeats`` in a built folder and read its figures.

    Raises
    ------
    ExportError
        When the folder has no built check program (run :func:`build` first) or the
        program prints no timing (no test vectors: generate with ``test_cases=``).
    """
    out = Path(out_dir)
    program = out / f"{name}_check"
    if not program.is_file():
        raise ExportError(f"{program} not found; run toolbox.export.build({str(out)!r}) "
                          f"after generate(..., name={name!r})")
    run = subprocess.run([f"./{program.name}", "testvectors.txt", str(int(repeats))],
                         cwd=out, capture_output=True, text=True)
    times, matched = _TIMES.search(run.stdout), _MATCHED.search(run.stdout)
    if times is None or matched is None:
        raise ExportError(f"{program} printed no timing (exit {run.returncode}); does "
                          f"{out / 'testvectors.txt'} hold test vectors?\n"
                          f"{(run.stdout + run.stderr)[-1000:]}")
    med, p99, mx = (float(v) for v in times.groups())
    return CheckTimes(int(repeats), med, p99, mx, *(int(v) for v in matched.groups()))
