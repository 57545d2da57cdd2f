"""The compiled core of the ``cbnb`` backend: ``csrc/hmpc_tree.c`` and DAQP 0.11's C
sources, built once per machine with the system C compiler and loaded with ctypes.

The library is built into ``$HMPC_CACHE/native/<digest>/`` (``~/.cache/hmpc`` by
default), the digest being the SHA-256 of every source file and flag, so a changed
source is built again and concurrent processes never see a half-written library (it is
written elsewhere and renamed into place).  DAQP's sources are those of the C export
(:mod:`toolbox.export.daqp_source`: the sdist of ``daqp==0.11.*``, fetched once with pip
into the same cache).  ``python -m toolbox.backends.native`` builds it (and fetches the
sources if needed).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

from ..errors import BackendNotInstalledError

CSRC = Path(__file__).with_name("csrc")
SOURCES = ("hmpc_tree.c", "hmpc_tree.h", "hmpc_presolve.c")
#: The interface version the Python side is written for (``hmpc_tree_version()``).
VERSION = 7
#: DAQP compiled as its Python package is (its setup.py), EXIT_OPTIMAL for old sources.
DAQP_FLAGS = ("-O3", "-fPIC", "-fassociative-math", "-fno-signed-zeros",
              "-fno-trapping-math", "-DEXIT_OPTIMAL=1", "-w")
OWN_FLAGS = ("-O2", "-fPIC", "-Wall")

_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None


class Problem(ctypes.Structure):
    """``hmpc_problem`` of hmpc_tree.h."""

    _fields_ = [("n", ctypes.c_int), ("m", ctypes.c_int), ("nb", ctypes.c_int),
                ("H", ctypes.c_void_p), ("f", ctypes.c_void_p), ("A", ctypes.c_void_p),
                ("lbA", ctypes.c_void_p), ("ubA", ctypes.c_void_p),
                ("lbx", ctypes.c_void_p), ("ubx", ctypes.c_void_p),
                ("c", ctypes.c_double), ("binary", ctypes.c_void_p),
                ("stage", ctypes.c_void_p), ("warm", ctypes.c_void_p),
                ("node_limit", ctypes.c_int), ("time_limit", ctypes.c_double),
                ("tighten", ctypes.c_int), ("fresh", ctypes.c_int),
                ("row_ids", ctypes.c_void_p), ("warm_only", ctypes.c_int),
                ("root_daqp", ctypes.c_int), ("no_cutoff", ctypes.c_int)]


class Result(ctypes.Structure):
    """``hmpc_result`` of hmpc_tree.h."""

    _fields_ = [(name, ctypes.c_int) for name in (
        "status", "detail", "aux", "has_point", "nodes", "pruned_bound", "pruned_parent",
        "pruned_infeasible", "farkas_lv", "incumbents", "iterations", "resumed",
        "predicted", "cut_off")] + \
        [(name, ctypes.c_double) for name in (
            "cost", "lower_bound", "leaf_gap", "primal", "integrality", "theta")] + \
        [("x", ctypes.c_void_p)]


class MIQPArgs(ctypes.Structure):
    """``hmpc_miqp_args`` of hmpc_presolve.c."""

    _fields_ = [("n", ctypes.c_int), ("m", ctypes.c_int), ("do_presolve", ctypes.c_int)] + \
        [(name, ctypes.c_void_p) for name in (
            "flat", "lbw", "ubw", "is_binary", "H", "f", "c", "A_full", "lbA_full",
            "ubA_full", "lbx", "ubx", "keep", "A", "lbA", "ubA")]


def cache_root() -> Path:
    """``$HMPC_CACHE`` or ``~/.cache/hmpc`` (as the C export's DAQP cache)."""
    return Path(os.environ.get("HMPC_CACHE", Path.home() / ".cache" / "hmpc"))


def compiler() -> str | None:
    """The C compiler used (``$CC`` or gcc), or None when there is none on PATH."""
    cc = os.environ.get("CC", "gcc")
    return shutil.which(cc)


def _daqp_csrc(download: bool) -> Path:
    from ..export.daqp_source import daqp_source  # the export's cache and checks
    from ..export.errors import ExportError

    try:
        return daqp_source(download=download)
    except ExportError as err:
        raise BackendNotInstalledError(
            f"backend 'cbnb' needs DAQP 0.11's C sources: {err}") from err


def _digest(daqp: Path, cc: str) -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (CSRC / name).read_bytes())
    for path in sorted((daqp / "src").glob("*.c")) + sorted((daqp / "include").glob("*.h")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    h.update(repr((DAQP_FLAGS, OWN_FLAGS, Path(cc).name)).encode())
    return h.hexdigest()[:16]


def library_path(download: bool = True) -> Path:
    """The built library (built now if needed).

    Raises
    ------
    BackendNotInstalledError
        No C compiler, no DAQP sources, or a failed build (with the compiler's output).
    """
    cc = compiler()
    if cc is None:
        raise BackendNotInstalledError(
            "backend 'cbnb' is compiled on first use and needs a C compiler (gcc) on "
            "PATH; install it (Debian: apt-get install gcc) or use backend 'bnb'")
    daqp = _daqp_csrc(download)
    target = cache_root() / "native" / _digest(daqp, cc) / "libhmpc_tree.so"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        objects = []
        units = [(src, DAQP_FLAGS) for src in sorted((daqp / "src").glob("*.c"))]
        units += [(CSRC / "hmpc_tree.c", OWN_FLAGS), (CSRC / "hmpc_presolve.c", OWN_FLAGS)]
        for src, flags in units:
            obj = Path(tmp) / (src.stem + ".o")
            _run([cc, *flags, f"-I{daqp / 'include'}", f"-I{CSRC}", "-c", str(src),
                  "-o", str(obj)])
            objects.append(str(obj))
        out = Path(tmp) / target.name
        _run([cc, "-shared", "-o", str(out), *objects, "-lm"])
        os.replace(out, target)                    # atomic: never a half-written library
    return target


def _run(cmd: list[str]) -> None:
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise BackendNotInstalledError(
            f"building backend 'cbnb' failed: `{' '.join(cmd)}`:\n"
            f"{(run.stdout + run.stderr)[-2000:]}")


def library(download: bool = True) -> ctypes.CDLL:
    """The loaded library (built and loaded once per process)."""
    global _LIB
    with _LOCK:
        if _LIB is None:
            lib = ctypes.CDLL(str(library_path(download)))
            lib.hmpc_tree_solve.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            lib.hmpc_tree_solve.restype = ctypes.c_int
            lib.hmpc_tree_memory_new.restype = ctypes.c_void_p
            lib.hmpc_tree_memory_free.argtypes = [ctypes.c_void_p]
            lib.hmpc_tree_memory_free.restype = None
            lib.hmpc_presolve.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 12
            lib.hmpc_presolve.restype = ctypes.c_int
            lib.hmpc_miqp_data.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 4 \
                + [ctypes.c_int] + [ctypes.c_void_p] * 12
            lib.hmpc_miqp_data.restype = ctypes.c_int
            lib.hmpc_miqp_data_args.argtypes = [ctypes.c_void_p]
            lib.hmpc_miqp_data_args.restype = ctypes.c_int
            lib.hmpc_farkas_check.argtypes = [ctypes.c_int, ctypes.c_int] + \
                [ctypes.c_void_p] * 6
            lib.hmpc_farkas_check.restype = ctypes.c_int
            lib.hmpc_tree_version.restype = ctypes.c_int
            if lib.hmpc_tree_version() != VERSION:
                raise BackendNotInstalledError(
                    f"the cbnb library has interface version {lib.hmpc_tree_version()}, "
                    f"this toolbox expects {VERSION}; delete {cache_root() / 'native'}")
            _LIB = lib
        return _LIB


def status() -> tuple[bool, str]:
    """Whether the library is usable without fetching anything, and why (not)."""
    if compiler() is None:
        return False, "needs a C compiler (gcc) on PATH to build its compiled core"
    try:
        library(download=False)
    except BackendNotInstalledError as err:
        return False, str(err)
    return True, "the toolbox's stage-wise branch and bound, compiled (C, DAQP 0.11 QPs)"


if __name__ == "__main__":                                   # pragma: no cover
    print(library_path(download=True))
