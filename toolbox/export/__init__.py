"""Export a :class:`~toolbox.mpc.HybridMPC` step as plain C (describe -> generate ->
build -> load).

* :func:`generate` writes the sources: the MIQP data through CasADi's code generation,
  a branch and bound (``tree=``: the toolbox's stage-wise tree of backend ``cbnb``, or
  DAQP 0.11's own) over DAQP's QPs (its C sources copied from the PyPI sdist), a
  Makefile, a check program and test vectors from the Python controller;
* :func:`build` runs ``make`` with the system gcc (static and shared library, check);
* :func:`load` wraps the shared library with the controller's call, and
  :class:`ExportedMPC` gives it the interface of ``HybridMPC.step`` for closed loops;
* :func:`generate_clearance` exports clearance rows (capsules on a kinematic chain
  against obstacle capsules: distances, normals, point Jacobians) as C;
* :func:`generate_library` exports CasADi functions (and dense QPs solved by DAQP) as a
  small C library, :func:`load_library` wraps it.

See docs/export.md.
"""

from __future__ import annotations

from .build import CheckTimes, build, check_times
from .clearance import ClearanceRowsLibrary, ClearanceSpec, generate_clearance, load_clearance
from .daqp_source import daqp_source
from .describe import Description, describe
from .errors import ExportError
from .generate import DEFAULT_TREE, TREES, Generated, default_test_states, generate
from .library import CFunction, FunctionLibrary, generate_library, load_library
from .loader import ExportedController, ExportedMPC, load

__all__ = ["DEFAULT_TREE", "TREES", "CFunction", "CheckTimes", "ClearanceRowsLibrary",
           "ClearanceSpec", "Description", "ExportError", "ExportedController",
           "ExportedMPC", "FunctionLibrary", "Generated", "build", "check_times",
           "daqp_source", "default_test_states", "describe", "generate",
           "generate_clearance", "generate_library", "load", "load_clearance",
           "load_library"]
