"""The output folder of ``hmpc run`` and ``hmpc compare``, and the run's log file.

:func:`prepare_output` is called before anything is simulated: the folder must be
creatable and writable, and empty, unless ``--overwrite`` is given and the folder is one
that hmpc wrote (it holds :data:`MARKER`), in which case its old content is removed first,
so that no file of another run (a stale ``replay.html``) stays beside the new ones.

:func:`events_to_file` sends the per-step events of a run (fallbacks, solver statuses,
guard responses: the ``problems``, ``toolbox`` and ``robots`` loggers) to the run's
``run.log`` instead of the terminal, where they would split the progress line; only
records logged with ``extra={"console": True}`` still reach the terminal.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import sys
import threading
from pathlib import Path

from toolbox.errors import ModelError

__all__ = ["MARKER", "prepare_output", "events_to_file", "LOGGERS"]

#: file that marks a folder as written by hmpc (what ``--overwrite`` may empty)
MARKER = ".hmpc-output"
#: the loggers whose records are a run's events
LOGGERS = ("problems", "toolbox", "robots")


def _writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f"{MARKER}.probe"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ModelError(f"cannot write to the output folder {folder}: "
                         f"{err.strerror or err}; give an --out folder you can write to") \
            from None


def prepare_output(folder: str | Path, overwrite: bool = False, command: str = "") -> Path:
    """Make ``folder`` ready for a new run's results, before the run starts.

    Parameters
    ----------
    folder : path
        The ``--out`` folder.
    overwrite : bool
        Replace the content of a folder that hmpc wrote before (marked by
        :data:`MARKER`).
    command : str
        Recorded in the marker.

    Raises
    ------
    ModelError
        The folder is a file, cannot be created or written, is not empty (without
        ``overwrite``), or holds files that hmpc did not write (with ``overwrite``).
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ModelError(f"--out {folder} is a file; give a folder")
    content = sorted(p.name for p in folder.iterdir() if p.name != MARKER) \
        if folder.is_dir() else []
    if content and not overwrite:
        shown = ", ".join(content[:4]) + (", ..." if len(content) > 4 else "")
        raise ModelError(f"--out {folder} is not empty ({shown}); give a new or empty folder, "
                         "or add --overwrite to replace the results of an earlier hmpc run "
                         "there")
    if content and not (folder / MARKER).is_file():
        raise ModelError(f"--out {folder} holds files that hmpc did not write (it has no "
                         f"{MARKER} marker); they are not deleted: give another folder")
    _writable(folder)
    for name in content:
        path = folder / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    (folder / MARKER).write_text(json.dumps({"written_by": "hmpc", "command": command}) + "\n")
    return folder


class _Console(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return bool(getattr(record, "console", False))


@contextlib.contextmanager
def events_to_file(path: str | Path, stream=None):
    """Within the block, records of :data:`LOGGERS` (WARNING and above) go to ``path``
    (truncated) and not to the terminal, except those logged with
    ``extra={"console": True}``, which go to ``stream`` (stderr) too."""
    handler = logging.FileHandler(path, mode="w", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    console = logging.StreamHandler(stream or sys.stderr)
    console.addFilter(_Console())
    console.setFormatter(logging.Formatter("warning: %(message)s"))
    loggers = [logging.getLogger(name) for name in LOGGERS]
    saved = [(lg.propagate, lg.level) for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.addHandler(console)
        lg.propagate = False
        if lg.level == logging.NOTSET:
            lg.setLevel(logging.WARNING)
    try:
        yield Path(path)
    finally:
        for lg, (propagate, level) in zip(loggers, saved, strict=True):
            lg.removeHandler(handler)
            lg.removeHandler(console)
            lg.propagate, lg.level = propagate, level
        handler.close()


_QUIET_LOCK = threading.Lock()
_QUIET: dict[tuple[str, ...], dict] = {}     # names -> {"depth", "levels"}

#: one closed-loop run at a time per process (the sweep's tasks hold it): the tasks of a
#: worker share the process's robot models, whose compiled kinematics evaluate in place
#: through CasADi buffers, which two threads must not use at once (a worker with two
#: threads crashed with a segmentation fault in the test suite).  Here, not in the sweep
#: module, so that a task function pickled by value (``python -m ...sweep``) refers to it
#: by its module.
RUN_LOCK = threading.Lock()


@contextlib.contextmanager
def quiet_loggers(*names: str):
    """The loggers ``names`` at ERROR while any block of this process is inside, their
    own levels back when the last one leaves: the sweep's tasks may run in threads of one
    worker, or in the caller's process, where a save and restore per task would race and
    leave them quiet.  (The lock lives here, in an importable module: a task pickled by
    value from ``python -m ...sweep`` refers to this function by reference.)"""
    key = tuple(names)
    with _QUIET_LOCK:
        state = _QUIET.setdefault(key, {"depth": 0, "levels": {}})
        if state["depth"] == 0:
            state["levels"] = {n: logging.getLogger(n).level for n in names}
            for n in names:
                logging.getLogger(n).setLevel(logging.ERROR)
        state["depth"] += 1
    try:
        yield
    finally:
        with _QUIET_LOCK:
            state["depth"] -= 1
            if state["depth"] == 0:
                for n, level in state["levels"].items():
                    logging.getLogger(n).setLevel(level)
