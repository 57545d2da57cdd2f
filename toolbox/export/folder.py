"""What every export folder shares: its ``meta.json``, the skip-if-unchanged check, the
copy of DAQP's sources and the loading of the built shared library."""

from __future__ import annotations

import ctypes
import json
import shutil
from collections.abc import Sequence
from pathlib import Path

from .errors import ExportError

META = "meta.json"


def unchanged_files(out: Path, digest: str,
                    files: Sequence[str] | None = None) -> list[str] | None:
    """The files of the export in ``out`` when its ``meta.json`` holds ``digest`` and
    every one of them exists (``files``, or those the meta records), else ``None``."""
    meta_path = out / META
    if not meta_path.is_file():
        return None
    try:
        old = json.loads(meta_path.read_text())
    except json.JSONDecodeError:
        return None
    listed = list(files) if files is not None else old.get("files", [])
    if old.get("hash") == digest and all((out / f).is_file() for f in listed):
        return listed
    return None


def replace_daqp(out: Path, src: Path | None) -> list[str]:
    """Remove ``out/daqp`` and, with ``src`` (a DAQP source tree), copy its ``include``
    and ``src`` there; returns the copied files relative to ``out``."""
    if (out / "daqp").exists():
        shutil.rmtree(out / "daqp")
    if src is None:
        return []
    shutil.copytree(src / "include", out / "daqp" / "include")
    shutil.copytree(src / "src", out / "daqp" / "src")
    return sorted(str(p.relative_to(out)) for p in (out / "daqp").rglob("*") if p.is_file())


def load_built(out: Path, generator: str) -> tuple[dict, ctypes.CDLL]:
    """The ``meta.json`` of the export in ``out`` and its loaded ``lib<name>.so``.

    ``generator`` names the function that writes such a folder, for the error message.
    """
    meta_path = out / META
    if not meta_path.is_file():
        raise ExportError(f"{out} has no {META}; run {generator} first")
    meta = json.loads(meta_path.read_text())
    path = out / f"lib{meta['name']}.so"
    if not path.is_file():
        raise ExportError(f"{path} is missing; run toolbox.export.build({out!s})")
    return meta, ctypes.CDLL(str(path.resolve()))
