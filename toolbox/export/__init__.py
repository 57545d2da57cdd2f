"""Export a :class:`~toolbox.mpc.HybridMPC` step as plain C (describe -> generate ->
build -> load).

* :func:`generate` writes the sources: the MIQP data through CasADi's code generation,
  DAQP 0.11's branch and bound (its C sources copied from the PyPI sdist), a Makefile,
  a check program and test vectors from the Python controller;
* :func:`build` runs ``make`` with the system gcc (static and shared library, check);
* :func:`load` wraps the shared library with the controller's call.

See docs/export.md.
"""

from __future__ import annotations

from .build import build
from .daqp_source import daqp_source
from .describe import Description, describe
from .errors import ExportError
from .generate import Generated, default_test_states, generate
from .loader import ExportedController, load

__all__ = ["Description", "ExportError", "ExportedController", "Generated", "build",
           "daqp_source", "default_test_states", "describe", "generate", "load"]
