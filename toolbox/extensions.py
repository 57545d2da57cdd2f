"""Commands contributed by packages built on the toolbox (``hmpc run``, ``hmpc export``...).

The generic layer does not import them; a package registers a command here by name, and
``hmpc`` looks it up at dispatch time.
"""

from __future__ import annotations

import importlib
import sys

from .errors import ModelError

#: command -> "module:function" taking the remaining argv and returning an exit code;
#: filled from the ``hmpc.commands`` entry points of installed packages
COMMANDS: dict[str, str] = {}
GROUP = "hmpc.commands"


def _discover() -> dict[str, str]:
    from importlib.metadata import entry_points

    found = {ep.name: ep.value for ep in entry_points(group=GROUP)}
    return {**found, **COMMANDS}


def dispatch(command: str, argv: list[str]) -> int:
    """Run an extension command."""
    commands = _discover()
    if command not in commands:
        known = ["solve", "simulate", "inspect", "backends", *sorted(commands)]
        print(f"hmpc: unknown command {command!r}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    module, func = commands[command].split(":")
    try:
        fn = getattr(importlib.import_module(module), func)
    except ImportError as err:
        raise ModelError(f"command {command!r} needs {module}: {err}") from err
    return int(fn(argv) or 0)
