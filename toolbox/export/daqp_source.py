"""DAQP's C sources for the exported code: from PyPI's source distribution, cached.

The repository holds none of DAQP's code.  :func:`daqp_source` returns a folder with
``include/`` and ``src/`` (DAQP's ``csrc``), either the one given, or the sdist of
``daqp==0.11.*`` fetched once with ``pip download --no-binary daqp`` into
``~/.cache/hmpc/`` and unpacked there.  Only DAQP itself is asked for as source: with
``--no-binary :all:`` pip would also build the sdist's build requirements (Cython) from
source to read its metadata, minutes on a fresh machine, past the download's time-out.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tarfile
from pathlib import Path

from .errors import ExportError

#: The DAQP release the export is written for (the sdist's ``csrc`` layout and API).
DAQP_SPEC = "daqp==0.11.*"

#: cache folder -> the error of a download that failed in this process (not retried: a
#: failing ``pip download`` can take its whole time-out, and callers ask again and again)
_FAILED_DOWNLOADS: dict[Path, ExportError] = {}


def cache_dir() -> Path:
    """Where the downloaded DAQP source is kept (``$HMPC_CACHE`` or ``~/.cache/hmpc``)."""
    return Path(os.environ.get("HMPC_CACHE", Path.home() / ".cache" / "hmpc"))


def _csrc_in(folder: Path) -> Path | None:
    """The folder holding DAQP's ``include/api.h`` and ``src/api.c`` under ``folder``."""
    if (folder / "include" / "api.h").is_file() and (folder / "src" / "api.c").is_file():
        return folder
    for api in sorted(folder.rglob("api.h")):
        root = api.parent.parent
        if (root / "src" / "api.c").is_file() and (root / "src" / "bnb.c").is_file():
            return root
    return None


def daqp_source(path: str | os.PathLike | None = None, *, download: bool = True) -> Path:
    """DAQP's C source folder (with ``include/`` and ``src/``).

    Parameters
    ----------
    path : path, optional
        A DAQP source tree (the sdist's root, its ``csrc`` or a git checkout), or an
        sdist ``.tar.gz``.  When absent, the cached sdist is used, downloaded first if
        needed.
    download : bool
        Allow ``pip download`` when nothing is cached.

    Raises
    ------
    ExportError
        When no source can be found or fetched (the message says how to provide one).
    """
    if path is not None:
        p = Path(path).expanduser()
        if p.is_file() and p.name.endswith((".tar.gz", ".tgz")):
            return _unpack(p)
        found = _csrc_in(p) if p.is_dir() else None
        if found is None:
            raise ExportError(f"no DAQP C sources (include/api.h, src/api.c) under {p}; "
                              f"give the unpacked sdist of {DAQP_SPEC} or its .tar.gz")
        return found
    root = cache_dir()
    for sdist in sorted(root.glob("daqp-0.11*.tar.gz"), reverse=True):
        return _unpack(sdist)
    if not download:
        raise ExportError(f"no cached DAQP source in {root}; run `pip download --no-deps "
                          f"--no-binary daqp '{DAQP_SPEC}' -d {root}` or pass daqp_source=")
    if root in _FAILED_DOWNLOADS:
        raise _FAILED_DOWNLOADS[root]
    root.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", "daqp",
           "--retries", "1", "--timeout", "20", DAQP_SPEC, "-d", str(root)]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise _download_failed(root, f"could not run pip to fetch DAQP ({err}); "
                                     "pass daqp_source=") from err
    sdists = sorted(root.glob("daqp-0.11*.tar.gz"), reverse=True)
    if run.returncode != 0 or not sdists:
        raise _download_failed(root, f"`{' '.join(cmd)}` failed: {run.stderr.strip()[-400:]}; "
                                     "download the sdist by hand and pass daqp_source=")
    return _unpack(sdists[0])


def _download_failed(root: Path, message: str) -> ExportError:
    """The error of a failed download into ``root``, remembered for this process."""
    _FAILED_DOWNLOADS[root] = ExportError(message)
    return _FAILED_DOWNLOADS[root]


def _unpack(sdist: Path) -> Path:
    """Unpack ``sdist`` next to itself (once) and return its C source folder."""
    target = sdist.parent / sdist.name[: -len(".tar.gz")]
    if not target.is_dir():
        with tarfile.open(sdist) as tar:
            tar.extractall(sdist.parent, filter="data")
    found = _csrc_in(target)
    if found is None:
        raise ExportError(f"{sdist} holds no DAQP C sources (include/api.h, src/api.c)")
    return found


def daqp_version(csrc: Path) -> str:
    """The version named by the sdist folder (``daqp-0.11.0``), or ``unknown``."""
    for parent in (csrc, *csrc.parents):
        if parent.name.startswith("daqp-"):
            return parent.name[len("daqp-"):]
    return "unknown"
