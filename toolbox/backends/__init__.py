"""MIQP backends: a registry of solvers keyed by name, each imported only when used.

>>> from toolbox.backends import solve, available_backends
>>> sol = solve(miqp, "daqp", time_limit=0.05)            # doctest: +SKIP
>>> available_backends()                                   # doctest: +SKIP
['daqp', 'bnb', 'enumeration', 'bonmin', 'gurobi', 'highs']

**The backend protocol** (a new backend is one module, registered in :data:`BACKENDS`):

* ``NAME: str`` — the registry key;
* ``is_available() -> (bool, reason)`` — usable now (package, licence), and why not;
* ``solve(miqp, *, time_limit=None, warm_start=None, **options) -> Solution``.
  It receives a validated :class:`~toolbox.miqp.MIQP` (binaries' bounds within [0, 1];
  ``warm_start`` checked to hold one finite value per binary, or ``None``) and returns a
  :class:`~toolbox.solution.Solution` whose ``status`` is one of
  :class:`~toolbox.solution.Status`, whose ``x`` (when it has one) holds every variable
  and whose ``cost`` is the original MIQP's cost at ``x``.  Infeasibility and limits are
  statuses, never exceptions.  It may refuse a problem class it cannot solve exactly
  (e.g. an MIQP handed to an MILP solver) by raising
  :class:`~toolbox.errors.BackendError` with a message naming the backends that can,
  and must refuse unknown options the same way.  It may attach a
  :class:`~toolbox.solution.Certificate` with ``leaf_gap`` set when its point is a
  certified pattern QP (:func:`~toolbox.backends.common.leaf_certificate`), which saves
  the registry the re-solve.

The shared pieces are public: :mod:`toolbox.backends.common` (binary bounds, pattern
and relaxation QPs, solutions) and :mod:`toolbox.backends.qp` (certified convex QPs).
:func:`solve` adds what is common to all: the checks (unknown name, missing package,
warm-start shape, time limit), the certificate of the answer
(:func:`toolbox.backends.certify.certify`: residuals, the pattern QP re-solved,
infeasibility confirmed by an independent solver) and the wall-clock time.
"""

from __future__ import annotations

import importlib
import importlib.util
import time
from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np

from ..errors import BackendError, BackendNotInstalledError, DimensionError
from ..miqp import MIQP
from ..solution import Solution, Status
from ._solution import evolve, with_timing
from .certify import certify

__all__ = ["BACKENDS", "BackendInfo", "solve", "available_backends", "backend_status",
           "register", "miqp_backends", "evolve"]


@dataclass(frozen=True)
class BackendInfo:
    """One registered backend.

    Attributes
    ----------
    module : str
        Module implementing it (imported lazily).
    package : str
        Importable top-level package it needs.
    install : str
        How to install that package.
    description : str
        One line on what it is and when to use it.
    milp_only : bool
        True for a backend that solves MILPs only (``H == 0``) and refuses MIQPs.
    node_limit : str
        The backend's own option that stops its search after a number of nodes (passed
        the ``node_limit`` of :func:`solve`), or ``""`` when it has none: the registry
        then solves to the end and turns a search longer than the budget into a limit
        status (see :func:`solve`).
    held_arrays : bool
        True for a backend that keeps no reference to the MIQP past its call (nor
        writes to it), so that a caller may hand it read-only views of buffers it
        rewrites at the next step, with their addresses (:mod:`.held`; the compiled
        per-step path does, for ``cbnb``).
    """

    module: str
    package: str
    install: str
    description: str
    milp_only: bool = False
    node_limit: str = ""
    held_arrays: bool = False


BACKENDS: dict[str, BackendInfo] = {
    "daqp": BackendInfo(
        "toolbox.backends.daqp", "daqp", 'pip install "daqp>=0.11"',
        "DAQP's dual active-set branch and bound (fixed variables substituted); the "
        "fastest for small strictly convex MIQPs (the real-time default); hands other "
        "problems to bnb"),
    "bnb": BackendInfo(
        "toolbox.backends.bnb", "daqp", 'pip install "daqp>=0.11"',
        "the toolbox's stage-wise branch and bound over certified DAQP QPs; exact by "
        "construction, also for singular H and MILPs", node_limit="node_limit"),
    "cbnb": BackendInfo(
        "toolbox.backends.cbnb", "daqp", 'pip install "daqp>=0.11" (and gcc)',
        "the toolbox's stage-wise branch and bound compiled (C, built on first use) over "
        "DAQP QPs, a tighter exact relaxation; exact by construction, the fastest for "
        "strictly convex MIQPs; hands other problems to bnb", node_limit="node_limit",
        held_arrays=True),
    "enumeration": BackendInfo(
        "toolbox.backends.enumeration", "daqp", 'pip install "daqp>=0.11"',
        "exact enumeration of admissible mode sequences, one QP each, pruned by valid "
        "lower bounds; a reference for up to a few thousand sequences"),
    "bonmin": BackendInfo(
        "toolbox.backends.bonmin", "casadi", 'pip install "casadi>=3.6"',
        "CasADi's bonmin (B-BB, NLP branch and bound with Ipopt); general but slow",
        node_limit="node_limit"),
    "gurobi": BackendInfo(
        "toolbox.backends.gurobi", "gurobipy", 'pip install "hmpc-toolbox[gurobi]"',
        "Gurobi through gurobipy (licence needed; the pip licence is size-limited)",
        node_limit="NodeLimit"),
    "highs": BackendInfo(
        "toolbox.backends.highs", "scipy", 'pip install "scipy>=1.10"',
        "HiGHS through scipy.optimize.milp; MILPs only (1-norm / inf-norm and linear "
        "costs), refuses an MIQP with a quadratic cost", milp_only=True,
        node_limit="node_limit"),
}


def register(name: str, info: BackendInfo, *, replace_existing: bool = False) -> None:
    """Add a backend to the registry (a new backend is one module plus this call).

    Parameters
    ----------
    name : str
        The key users pass as ``backend=``.
    info : BackendInfo
        Where the module is and what it needs; the module implements the protocol of
        this package's docstring.
    replace_existing : bool
        Allow replacing a registered backend of the same name.

    Raises
    ------
    BackendError
        For a name already registered (without ``replace_existing``) or not a string.
    """
    if not isinstance(name, str) or not name:
        raise BackendError(f"a backend name must be a non-empty string, got {name!r}")
    if name.lower() in BACKENDS and not replace_existing:
        raise BackendError(f"backend {name!r} is already registered; pass "
                           "replace_existing=True to replace it")
    BACKENDS[name.lower()] = info


def miqp_backends() -> list[str]:
    """The installed backends that solve MIQPs (not only MILPs)."""
    return [name for name in available_backends() if not BACKENDS[name].milp_only]


def _installed(info: BackendInfo) -> bool:
    try:
        return importlib.util.find_spec(info.package) is not None
    except (ImportError, ValueError):
        return False


#: Backend modules already resolved, per registry entry (a changed entry is resolved
#: again, with the checks and messages of :func:`_resolve`).
_RESOLVED: dict[BackendInfo, ModuleType] = {}


def _module(name: str) -> ModuleType:
    """The backend module for ``name``, with the errors promised by :func:`solve`."""
    key = name.lower() if isinstance(name, str) else name
    info = BACKENDS.get(key) if isinstance(key, str) else None
    module = _RESOLVED.get(info) if info is not None else None
    if module is None:
        module = _resolve(name, key)
        _RESOLVED[BACKENDS[key]] = module
    return module


def _resolve(name: str, key: str) -> ModuleType:
    if key not in BACKENDS:
        raise BackendError(f"unknown MIQP backend {name!r}; known backends: "
                           f"{', '.join(BACKENDS)}")
    info = BACKENDS[key]
    if not _installed(info):
        raise BackendNotInstalledError(
            f"backend {key!r} needs the package {info.package!r}, which is not installed. "
            f"Installed backends: {', '.join(available_backends()) or 'none'}. "
            f"Install it with: {info.install}")
    try:
        return importlib.import_module(info.module)
    except ImportError as exc:
        raise BackendNotInstalledError(
            f"backend {key!r} could not be imported ({exc}). Installed backends: "
            f"{', '.join(available_backends()) or 'none'}. Reinstall with: {info.install}"
        ) from exc


def backend_status() -> dict[str, tuple[bool, str]]:
    """For every registered backend: whether it is usable now, and why (not).

    Returns
    -------
    dict
        ``name -> (usable, reason)``; e.g. ``("gurobi", (False, "gurobipy is not
        installed: pip install ..."))``.
    """
    out: dict[str, tuple[bool, str]] = {}
    for name, info in BACKENDS.items():
        if not _installed(info):
            out[name] = (False, f"{info.package} is not installed: {info.install}")
            continue
        try:
            out[name] = importlib.import_module(info.module).is_available()
        except ImportError as exc:
            out[name] = (False, f"import failed: {exc}")
    return out


def available_backends() -> list[str]:
    """Names of the backends that are installed and usable right now (licence included)."""
    return [name for name, (ok, _) in backend_status().items() if ok]


def _check_warm_start(miqp: MIQP, warm_start: np.ndarray | None) -> np.ndarray | None:
    if warm_start is None:
        return None
    ws = np.asarray(warm_start, float).reshape(-1)
    if ws.size != miqp.binary.size:
        raise DimensionError(
            f"warm_start must have one value per binary ({miqp.binary.size}, in the order "
            f"of miqp.binary), got {ws.size}")
    if not np.isfinite(ws).all():
        raise DimensionError("warm_start must hold finite 0/1 values")
    return ws


def _node_option(backend: str, node_limit: int | None) -> dict:
    """The backend's own node-limit option for ``node_limit`` (empty without one)."""
    if node_limit is None:
        return {}
    if isinstance(node_limit, bool) or not isinstance(node_limit, (int, np.integer)) \
            or node_limit < 1:
        raise BackendError(f"node_limit must be a positive integer, got {node_limit!r}")
    option = BACKENDS[backend.lower()].node_limit
    return {option: int(node_limit)} if option else {}


def _over_budget(miqp: MIQP, sol: Solution, warm_start: np.ndarray | None,
                 node_limit: int) -> Solution:
    """A search that needed more nodes than the budget, as a limit status."""
    from .common import PatternQP, binary_bounds, leaf_certificate, make_solution

    lo, hi = binary_bounds(miqp)
    guess = PatternQP(miqp).guess(warm_start, lo, hi)
    status = Status.TIME_LIMIT_FEASIBLE if guess else Status.TIME_LIMIT_NO_INCUMBENT
    text = (f"node budget {node_limit} exceeded ({sol.backend} needed {sol.nodes} nodes); "
            + ("the warm start's pattern is returned" if guess else "no incumbent"))
    out = make_solution(miqp, status, None if guess is None else guess.x, nodes=sol.nodes,
                        backend=sol.backend, message=text)
    return out if guess is None else replace(out, certificate=leaf_certificate(guess))


def solve(miqp: MIQP, backend: str = "daqp", *, time_limit: float | None = None,
          node_limit: int | None = None, warm_start: np.ndarray | None = None,
          **options) -> Solution:
    """Solve an MIQP with the named backend.

    Parameters
    ----------
    miqp : MIQP
        The problem; binaries must have bounds within [0, 1].
    backend : str
        A key of :data:`BACKENDS` (``"daqp"``, ``"bnb"``, ``"enumeration"``,
        ``"bonmin"``, ``"gurobi"``, ``"highs"``).
    time_limit : float, optional
        Wall-clock budget, s.  On expiry the status is ``TIME_LIMIT_FEASIBLE`` (with the
        best point found) or ``TIME_LIMIT_NO_INCUMBENT``.  Its outcome depends on the
        machine and its load.
    node_limit : int, optional
        Budget in branch-and-bound nodes (QPs for ``bnb``), the same on any machine: a
        backend with a node option (``BackendInfo.node_limit``) stops there, with the
        limit statuses above; for the others (DAQP's search has no such setting) the
        search runs to the end and, when it needed more nodes than the budget, the
        answer is replaced by the warm start's certified pattern QP
        (``TIME_LIMIT_FEASIBLE``) or by ``TIME_LIMIT_NO_INCUMBENT``, as a real-time
        search stopped at the budget would have no better guarantee.  Deterministic
        because the backends are.
    warm_start : numpy.ndarray, optional
        Guess of the binary values in the order of ``miqp.binary`` (e.g. the previous
        step's shifted sequence).  It may be infeasible; backends that cannot use it
        ignore it.  It never changes the optimum.
    **options
        Backend-specific options (see each backend module).

    Returns
    -------
    Solution
        Status, cost of the original MIQP at ``x``, ``x``, modes, ``solve_time_s``
        (wall clock of the backend call and its certificate, s), nodes, backend name,
        message and :class:`~toolbox.solution.Certificate`.  Infeasibility is a status,
        not an exception; what each status guarantees is in docs/design.md.

    Raises
    ------
    BackendError
        Unknown backend or invalid option.
    BackendNotInstalledError
        The backend's package is missing (the message names the pip command).
    NotBinaryError
        A binary has bounds outside [0, 1].
    """
    module = _module(backend)
    if time_limit is not None and not (float(time_limit) > 0.0):
        raise BackendError(f"time_limit must be a positive number of seconds, "
                           f"got {time_limit!r}")
    ws = _check_warm_start(miqp, warm_start)
    native = _node_option(backend, node_limit)
    miqp.check_binaries()
    t0 = time.perf_counter()
    sol = module.solve(miqp, time_limit=time_limit, warm_start=ws, **native, **options)
    if sol.backend != module.NAME or sol.solve_time_s != 0.0:
        sol = with_timing(sol, 0.0, module.NAME)
    if node_limit is not None and not native and sol.nodes > node_limit:
        sol = _over_budget(miqp, sol, ws, node_limit)
    t1 = time.perf_counter()
    sol = certify(miqp, sol)
    t2 = time.perf_counter()
    if sol.certificate is None:
        return with_timing(sol, t2 - t0, module.NAME)
    return evolve(sol, certificate=evolve(sol.certificate, time_s=t2 - t1),
                  solve_time_s=t2 - t0, backend=module.NAME)
