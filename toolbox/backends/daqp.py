"""DAQP backend: the branch and bound of the standalone ``daqp`` package (0.11+).

Binaries are simple bounds with DAQP's binary flag (sense 16, bounds exactly [0, 1]);
equality rows get sense 5.  DAQP needs a strictly convex Hessian, so
:func:`~toolbox.backends._convexify.convexify` builds one that keeps the answer exact:

* on a binary, ``eps/2 (x^2 - x)`` is zero at 0 and 1: adding it changes no integer
  point's cost (and only loosens the relaxation by ``eps/8``);
* on continuous directions with no curvature (e.g. ``z = d*f`` columns), a small
  proximal term ``eps_j/2 (x_j - m_j)^2`` centred in the box is added, with
  ``eps_j = 1e-7 * scale / width_j^2``; it can bias the choice of binaries by at most
  ``sum eps_j width_j^2 / 8`` (reported in the message when not negligible).

When only binaries were regularised, the leaf DAQP returns is already the exact
optimum of its binary pattern (the added term is a constant once the binaries are
fixed).  Otherwise — continuous regularisation, or an exit flag other than 1 — the
continuous part is re-solved exactly with the original Hessian for the pattern found
(:class:`~toolbox.backends._qp.FixedBinaryQP`).  The reported cost is always that of the
original MIQP.  ``eps_prox > 0`` silently turns DAQP's branch and bound off, so it is
refused.

DAQP can cycle on degenerate, very singular problems (e.g. the sparse formulation, with
states as variables).  A failed search is retried with stronger regularisation, then
with DAQP's own (:data:`_ATTEMPTS`); if all fail, the exact ``enumeration`` backend
answers when the problem is small enough (``fallback=True``), and the message says so.

DAQP checks its ``time_limit`` inside node QPs and every 32 nodes, so a solve can
overrun a tight limit by a few node solves.

Per-call cost (a controller calls this every few tens of milliseconds): the bounds and
flags in DAQP's layout are cached per structure (:mod:`~toolbox.backends._layout`), the
regularised Hessian per Hessian (:func:`~toolbox.backends._convexify.convexify`, which
also skips the factorisation check when a recent Hessian proves strict convexity), the
search runs through ``daqp.solve`` (one C setup and solve), and on the common path — an
exit flag 1 with only the binaries regularised — neither the continuous QP nor the warm
start's QP is built: the snapped leaf is checked for feasibility and returned.  Every
cache is keyed by the bytes of the data it depends on, so the answers are those of an
uncached solve.  ``daqp.Model.update`` is not used: on the manipulator's MIQPs, updating
A gave wrong answers and aborted the process (heap corruption) with daqp 0.11, so every
call sets DAQP up afresh.
"""

from __future__ import annotations

import functools
import importlib.metadata
from dataclasses import replace

import daqp
import numpy as np

from ..errors import BackendError
from ..miqp import MIQP
from ..solution import Solution, Status
from . import _qp
from ._convexify import BINARY_EPS, CONTINUOUS_EPS, convexify
from ._layout import daqp_layout
from ._qp import Deadline, FixedBinaryQP, make_solution
from ._solution import new_solution

NAME = "daqp"
#: The registry may leave the check of the binaries' bounds to :func:`solve` (it is
#: the first thing it does, cached with the bounds).
CHECKS_BINARIES_FIRST = True


def is_available() -> tuple[bool, str]:
    """Whether the ``daqp`` package offers the API used here, and why not."""
    if not hasattr(daqp, "Model"):
        return False, "the installed daqp has no daqp.Model; install daqp>=0.11"
    try:
        version = importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        version = "(version unknown)"
    return True, f"daqp {version}"


@functools.lru_cache(maxsize=1)
def _setting_names() -> frozenset[str]:
    return frozenset(daqp.Model().settings)


def daqp_settings(options: dict) -> dict:
    """Validate DAQP settings passed as ``**options``.

    Raises
    ------
    BackendError
        For unknown keys, or ``eps_prox > 0`` (which turns branch and bound off).
    """
    if not options:
        return {}
    known = _setting_names()
    unknown = sorted(set(options) - known)
    if unknown:
        raise BackendError(f"daqp backend: unknown option(s) {unknown}; "
                           f"DAQP settings are {sorted(known)}")
    if float(options.get("eps_prox", 0.0)) > 0.0:
        raise BackendError("daqp backend: eps_prox > 0 turns DAQP's branch and bound off "
                           "(binaries would be relaxed); leave eps_prox at its default")
    return dict(options)


def _limit_status(incumbent: _qp.QPResult | None) -> Status:
    return Status.TIME_LIMIT_FEASIBLE if incumbent is not None else \
        Status.TIME_LIMIT_NO_INCUMBENT


def _inexact_search(settings: dict) -> bool:
    """True when the settings let DAQP stop at a suboptimal leaf."""
    return float(settings.get("rel_subopt", 0.0)) > 0.0 or \
        float(settings.get("abs_subopt", 0.0)) > 0.0


def solve(miqp: MIQP, *, time_limit: float | None = None,
          warm_start: np.ndarray | None = None, fallback: bool = True,
          **options) -> Solution:
    """Solve ``miqp`` with DAQP's branch and bound.

    Parameters
    ----------
    miqp : MIQP
        The problem (H positive semidefinite).
    time_limit : float, optional
        Wall-clock budget, s (DAQP's ``time_limit`` setting).
    warm_start : numpy.ndarray, optional
        Guess of the binaries (order of ``miqp.binary``).  If its continuous QP is
        feasible it is an incumbent: returned on a time or iteration limit, compared
        with DAQP's leaf whenever that leaf is not proven optimal (early stop, polished
        leaf, accepted suboptimality), and, when the search ends without a leaf
        (infeasible, iteration limit, failure), handed to DAQP as primal start for a
        second search.  Its QP is solved only when one of these cases arises (with
        ``rel_subopt`` or ``abs_subopt`` set: before the search, as primal start).
        After a proven exact optimum it cannot improve the answer and is not evaluated,
        so the answer is the same with and without a warm start.
    fallback : bool
        When every variant of the search fails (DAQP cycling on a degenerate problem),
        answer with the exact ``enumeration`` backend if the problem is small enough.
    **options
        DAQP settings, e.g. ``iter_limit`` (per node QP), ``primal_tol``,
        ``rel_subopt`` / ``abs_subopt`` (accepted suboptimality of the search).

    Returns
    -------
    Solution
        ``nodes`` is DAQP's count of explored nodes.
    """
    deadline = Deadline(time_limit)
    lay, A = daqp_layout(miqp)             # cached per structure; checks the binaries
    settings = daqp_settings(options)
    lo, hi, free = lay.lo, lay.hi, lay.free
    if lay.suspect:
        why = _qp.trivial_infeasibility(miqp, lo, hi, lay.zero)
        if why:
            return make_solution(miqp, Status.INFEASIBLE, backend=NAME, message=why)
    qp_settings = {k: v for k, v in settings.items() if k != "time_limit"}
    # The exact continuous QP (a DAQP setup of its own) is needed for polishing, when
    # every binary is fixed and for the warm start's incumbent: built only then.
    qp: FixedBinaryQP | None = None
    incumbent: _qp.QPResult | None = None
    guessed = warm_start is None

    def warm_incumbent() -> _qp.QPResult | None:
        nonlocal qp, incumbent, guessed
        if not guessed:
            guessed = True
            qp = qp or FixedBinaryQP(miqp, qp_settings)
            incumbent = _qp.evaluate_guess(qp, warm_start, lo, hi)
        return incumbent

    if free.size == 0:
        qp = FixedBinaryQP(miqp, qp_settings)
        res = qp.solve(lo)
        return _from_qp(miqp, res, nodes=1, message=_qp.daqp_exit_text(res.exitflag))
    inexact = _inexact_search(settings)
    if inexact:                            # the incumbent may beat DAQP's answer
        warm_incumbent()
    if deadline.expired():
        warm_incumbent()
        return make_solution(miqp, _limit_status(incumbent),
                             None if incumbent is None else incumbent.x, backend=NAME,
                             message="time limit reached before branch and bound")

    bounds, sense = (lay.bu, lay.bl), lay.sense
    start = None if incumbent is None else incumbent.x

    # DAQP can cycle on degenerate (very singular) problems: retry a failed search with
    # stronger regularisation, then with DAQP's own, before giving up.
    retry = _RETRY if "iter_limit" in settings else _RETRY_ITERLIMIT

    def search(start: np.ndarray | None) -> tuple[np.ndarray, int, int, list, float | None]:
        count, tried = 0, []
        for binary_eps, continuous_eps, extra in _ATTEMPTS:
            if binary_eps is None:         # DAQP regularises singular directions itself
                H, f, bias = miqp.H, miqp.f, None
            else:
                H, f, bias = convexify(miqp, free, binary_eps, continuous_eps)
            if time_limit is not None:
                settings["time_limit"] = max(deadline.remaining(), 1e-9)
            x, exitflag, nodes = _branch_and_bound(H, f, A, bounds, sense,
                                                   {**extra, **settings} if extra else
                                                   settings, start)
            count += nodes
            tried.append(exitflag)
            if exitflag not in retry or deadline.expired():
                break
        return x, exitflag, count, tried, bias

    x, exitflag, nodes, tried, bias = search(start)
    if start is None and warm_start is not None and exitflag not in _LEAF_EXITS \
            and exitflag != _qp.EXIT_TIMELIMIT and not deadline.expired() \
            and warm_incumbent() is not None:
        # No leaf (DAQP found the problem infeasible, hit an iteration limit or failed):
        # search again from the feasible warm start, as DAQP's primal start, which can
        # get a degenerate search through.
        x, exitflag, more, tried, bias = search(incumbent.x)
        nodes += more
        inexact = True                     # compare the leaf with the incumbent
    text = _qp.daqp_exit_text(exitflag)
    if len(tried) > 1:
        text += f" after {len(tried)} attempts (exit flags {tried})"

    if exitflag == _qp.EXIT_OPTIMAL and bias == 0.0 and not inexact:
        # Only the binaries were regularised, by a term that is constant once they are
        # fixed, and the search is exact: the leaf's x, binaries snapped to 0/1, solves
        # the MIQP exactly if it is feasible (checked with the tolerance of
        # :func:`_qp.feasible`, on the bounds handed to DAQP).
        b = miqp.binary
        xb = np.rint(x[b])
        np.minimum(np.maximum(xb, lo, out=xb), hi, out=xb)   # round_binaries
        x[b] = xb
        if lay.feasible(x, A):
            return new_solution(Status.OPTIMAL, _qp.objective(miqp, x), x,
                                lay.modes_of(xb), nodes, NAME, text)
    if exitflag in _LEAF_EXITS:
        leaf = None
        if exitflag == _qp.EXIT_OPTIMAL and bias is not None and bias == 0.0:
            leaf = _exact_leaf(miqp, x, lo, hi)
        if leaf is None or not leaf.ok:
            qp = qp or FixedBinaryQP(miqp, qp_settings)
            leaf = _qp.polish(qp, x, lo, hi)
        found = _qp.best_of(leaf, warm_incumbent())
        if found is None:
            return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                                 message=f"{text}, but its binary pattern has no feasible "
                                 "continuous point; tighten primal_tol")
        status = Status.TIME_LIMIT_FEASIBLE if exitflag == _qp.EXIT_FEASIBLE else \
            Status.OPTIMAL
        if status is Status.OPTIMAL and bias is None:
            text += ("; solved with DAQP's own regularisation of the singular directions, "
                     "the choice of binaries is exact up to that regularisation")
        elif status is Status.OPTIMAL and bias > 1e-9 * max(1.0, abs(found.cost)):
            text += "; zero-curvature continuous columns were regularised, so the cost may "
            text += (f"exceed the optimum by up to {bias:.3g}" if np.isfinite(bias) else
                     "exceed the optimum slightly (a regularised column is unbounded)")
        return make_solution(miqp, status, found.x, cost=found.cost, nodes=nodes,
                             backend=NAME, message=text)
    if exitflag == _qp.EXIT_INFEASIBLE:
        if warm_incumbent() is not None:
            return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                                 message="DAQP reported infeasible although the warm start "
                                 "is feasible; loosen primal_tol or use 'enumeration'")
        return make_solution(miqp, Status.INFEASIBLE, nodes=nodes, backend=NAME, message=text)
    if exitflag in (_qp.EXIT_TIMELIMIT, _qp.EXIT_ITERLIMIT):
        hint = "" if exitflag == _qp.EXIT_TIMELIMIT else "; raise iter_limit"
        warm_incumbent()
        return make_solution(miqp, _limit_status(incumbent),
                             None if incumbent is None else incumbent.x, nodes=nodes,
                             backend=NAME, message=text + hint)
    if fallback and exitflag in retry and not deadline.expired():
        rescue = _enumerate(miqp, deadline, warm_start, text)
        if rescue is not None:
            return replace(rescue, nodes=rescue.nodes + nodes)
    hints = {
        _qp.EXIT_UNBOUNDED: "; give the continuous variables finite bounds",
        _qp.EXIT_NONCONVEX: "; H must be positive semidefinite",
        _qp.EXIT_OVERDETERMINED_INITIAL: "; remove linearly dependent equality rows",
        _qp.EXIT_CYCLE: "; try backend 'enumeration' or 'gurobi'",
    }
    return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                         message=text + hints.get(exitflag, ""))


def _enumerate(miqp: MIQP, deadline: Deadline, warm_start: np.ndarray | None,
               why: str) -> Solution | None:
    """The exact enumeration's answer after DAQP failed, or ``None`` if it has none."""
    from . import enumeration

    try:
        sol = enumeration.solve(miqp, warm_start=warm_start,
                                time_limit=None if deadline.time_limit is None else
                                max(deadline.remaining(), 1e-9))
    except BackendError:                   # too many assignments to enumerate
        return None
    if sol.status is Status.SOLVER_ERROR:
        return None
    return replace(sol, backend=NAME,
                   message=f"{why}; answered by exact enumeration: {sol.message}")


#: Regularisations tried in turn: (binary eps, continuous eps, DAQP settings); ``None``
#: leaves the singular directions to DAQP's own proximal regularisation.
_ATTEMPTS = ((BINARY_EPS, CONTINUOUS_EPS, {}), (1e-4, 1e-5, {}),
             (None, None, {"pivot_tol": 1e-6}), (1e-2, 1e-3, {}))
#: Exit flags of a failed search worth retrying with another variant.
_RETRY_EXITS = (_qp.EXIT_CYCLE, _qp.EXIT_UNBOUNDED, _qp.EXIT_NONCONVEX,
                _qp.EXIT_OVERDETERMINED_INITIAL, _qp.EXIT_UNSUPPORTED)
_RETRY = frozenset(_RETRY_EXITS)
#: Exit flags that come with an integer-feasible leaf.
_LEAF_EXITS = frozenset((_qp.EXIT_OPTIMAL, _qp.EXIT_SOFT_OPTIMAL, _qp.EXIT_OPTIMAL_INEXACT,
                         _qp.EXIT_FEASIBLE))
#: Without a user ``iter_limit``, hitting DAQP's default one is also worth a retry.
_RETRY_ITERLIMIT = _RETRY | {_qp.EXIT_ITERLIMIT}


def _branch_and_bound(H: np.ndarray, f: np.ndarray, A: np.ndarray,
                      bounds: tuple[np.ndarray, np.ndarray], sense: np.ndarray,
                      settings: dict, start: np.ndarray | None) -> tuple[np.ndarray, int, int]:
    """One DAQP branch-and-bound run; returns ``(x, exitflag, nodes)``.

    ``daqp.solve`` sets up, solves and frees a workspace in one call, cheaper than a
    ``daqp.Model`` (same C calls, hence the same answer); it leaves its input arrays
    untouched, so they may be reused by a retry.
    """
    try:
        x, _, exitflag, info = daqp.solve(H, f, A, bounds[0], bounds[1], sense,
                                          primal_start=start, **settings)
    except TypeError:                      # a setting daqp.solve does not take
        model = daqp.Model()
        model.settings = settings
        flag, _ = model.setup(np.ascontiguousarray(H), np.array(f, float), A,
                              bounds[0].copy(), bounds[1].copy(), sense.copy(),
                              primal_start=start)
        if flag < 0:
            return np.zeros(H.shape[0]), int(flag), 0
        x, _, exitflag, info = model.solve()
    return x, int(exitflag), int(info.get("nodes", 0))


def _exact_leaf(miqp: MIQP, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> _qp.QPResult:
    """The branch-and-bound leaf ``x`` with its binaries snapped to exactly 0/1."""
    x = np.asarray(x, float).copy()
    x[miqp.binary] = _qp.round_binaries(miqp, x, lo, hi)
    if not _qp.feasible(miqp, x):
        return _qp.QPResult(Status.INFEASIBLE)
    return _qp.QPResult(Status.OPTIMAL, x, _qp.objective(miqp, x), _qp.EXIT_OPTIMAL)


def _from_qp(miqp: MIQP, res: _qp.QPResult, *, nodes: int, message: str) -> Solution:
    """Solution of a problem whose binaries are all fixed (one continuous QP)."""
    if res.ok:
        return make_solution(miqp, Status.OPTIMAL, res.x, nodes=nodes, backend=NAME,
                             message=message)
    status = Status.INFEASIBLE if res.status is Status.INFEASIBLE else Status.SOLVER_ERROR
    return make_solution(miqp, status, nodes=nodes, backend=NAME, message=message)
