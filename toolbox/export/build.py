"""Compile an exported folder with the system compiler (``make``, gcc -O3)."""

from __future__ import annotations

import shutil
import subprocess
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
