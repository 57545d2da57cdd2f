"""Commands contributed by packages built on the toolbox (``hmpc run``, ``hmpc export``...).

The generic layer does not import them; a package registers a command here by name, and
``hmpc`` looks it up at dispatch time.
"""

from __future__ import annotations

import importlib
import sys

from .errors import ModelError

#: command -> "module:function" taking the remaining argv and returning an exit code
COMMANDS: dict[str, str] = {}


def dispatch(command: str, argv: list[str]) -> int:
    """Run an extension command."""
    if command not in COMMANDS:
        known = ["solve", "simulate", "inspect", "backends", *sorted(COMMANDS)]
        print(f"hmpc: unknown command {command!r}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    module, func = COMMANDS[command].split(":")
    try:
        fn = getattr(importlib.import_module(module), func)
    except ImportError as err:
        raise ModelError(f"command {command!r} needs {module}: {err}") from err
    return int(fn(argv) or 0)
