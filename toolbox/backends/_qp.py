"""Pieces shared by the MIQP backends.

* :func:`binary_bounds` — the integer bounds of the binaries (after ``check_binaries``);
* :func:`trivial_infeasibility` — empty boxes and rows that no point can satisfy;
* :class:`FixedBinaryQP` — the convex QP in the continuous variables left when every
  binary is fixed, solved exactly by DAQP (set up once, updated per binary pattern);
* :class:`Deadline` and :func:`make_solution`.

Every backend reports the cost of the *original* MIQP at the point it returns.  Where
its point may be inexact (Ipopt inside bonmin, Gurobi's tolerances, DAQP with
regularised continuous columns) it re-solves the continuous part exactly for the binary
pattern it chose ("polishing", :func:`polish`), so that it returns the exact optimum of
that pattern.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np

from ..miqp import MIQP
from ..solution import Solution, Status
from ._solution import new_solution

#: DAQP's infinity (bounds beyond it are treated as absent).
DAQP_INF = 1e30
#: DAQP constraint flags (``sense``): equality and binary constraints.
SENSE_EQUALITY = 5
SENSE_BINARY = 16
#: Feasibility tolerance used to accept a point, relative to ``1 + |bound|``.
FEAS_TOL = 1e-6

# DAQP exit flags (daqp 0.11, csrc/include/constants.h).
EXIT_FEASIBLE = 5           # integer feasible, branch and bound stopped early
EXIT_OPTIMAL_INEXACT = 4
EXIT_SOFT_OPTIMAL = 2
EXIT_OPTIMAL = 1
EXIT_INFEASIBLE = -1
EXIT_CYCLE = -2
EXIT_UNBOUNDED = -3
EXIT_ITERLIMIT = -4
EXIT_NONCONVEX = -5
EXIT_OVERDETERMINED_INITIAL = -6
EXIT_TIMELIMIT = -7
EXIT_UNSUPPORTED = -8

DAQP_EXIT_TEXT = {
    EXIT_FEASIBLE: "integer feasible, search stopped early",
    EXIT_OPTIMAL_INEXACT: "optimal, but reported inexact",
    EXIT_SOFT_OPTIMAL: "optimal with violated soft constraints",
    EXIT_OPTIMAL: "optimal",
    EXIT_INFEASIBLE: "infeasible",
    EXIT_CYCLE: "cycling detected in the active-set iterations",
    EXIT_UNBOUNDED: "unbounded below",
    EXIT_ITERLIMIT: "iteration limit reached",
    EXIT_NONCONVEX: "the Hessian is not positive definite",
    EXIT_OVERDETERMINED_INITIAL: "the initial working set is overdetermined",
    EXIT_TIMELIMIT: "time limit reached",
    EXIT_UNSUPPORTED: "unsupported problem",
}


def daqp_exit_text(exitflag: int) -> str:
    """Human-readable meaning of a DAQP exit flag."""
    return f"DAQP exit flag {exitflag} ({DAQP_EXIT_TEXT.get(exitflag, 'unknown')})"


def to_daqp_bounds(values: np.ndarray) -> np.ndarray:
    """Clip ``±inf`` (and anything beyond) to DAQP's ``±1e30``."""
    return np.clip(np.asarray(values, float), -DAQP_INF, DAQP_INF)


class Deadline:
    """Wall-clock budget of one solve.

    Parameters
    ----------
    time_limit : float or None
        Budget, s; ``None`` means no limit.
    """

    def __init__(self, time_limit: float | None) -> None:
        self.time_limit = time_limit
        self.start = time.perf_counter()
        self.end = np.inf if time_limit is None else self.start + float(time_limit)

    def remaining(self) -> float:
        """Time left, s (``inf`` without a limit, never negative)."""
        return max(0.0, self.end - time.perf_counter())

    def expired(self) -> bool:
        """True once the budget is spent."""
        return time.perf_counter() >= self.end


def binary_bounds(miqp: MIQP) -> tuple[np.ndarray, np.ndarray]:
    """Integer bounds of the binaries, in the order of ``miqp.binary``.

    Raises :class:`~toolbox.errors.NotBinaryError` for a binary whose bounds are not
    within [0, 1].  Bounds such as [0, 0.5] become [0, 0] (a fixed binary); an interval
    with no integer in it gives ``lo > hi`` (reported as infeasible by the backends).

    Returns
    -------
    lo, hi : numpy.ndarray of float
        0/1 values, one per binary.
    """
    b = miqp.binary
    lb, ub = miqp.lbx[b], miqp.ubx[b]
    if not ((lb >= 0.0) & (ub <= 1.0) & (lb <= ub)).all():
        miqp.check_binaries()              # raises with the message (NaN bounds pass)
    return np.ceil(lb - 1e-9), np.floor(ub + 1e-9)


def zero_rows(miqp: MIQP) -> np.ndarray:
    """Mask of the rows of A with no nonzero coefficient (DAQP cannot normalise them)."""
    return ~miqp.A.any(axis=1)


def trivial_infeasibility(miqp: MIQP, lo: np.ndarray, hi: np.ndarray,
                          zero: np.ndarray | None = None) -> str:
    """Why the MIQP is infeasible before any solve, or ``""`` if no such reason is seen.

    ``zero`` is the mask of :func:`zero_rows`, if the caller has it already.
    """
    bad = np.flatnonzero(miqp.lbx > miqp.ubx)
    if bad.size:
        i = int(bad[0])
        return (f"variable {miqp.label(i)} has an empty box "
                f"[{miqp.lbx[i]}, {miqp.ubx[i]}]")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(miqp.binary[bad[0]])
        return (f"binary {miqp.label(i)} has bounds [{miqp.lbx[i]}, {miqp.ubx[i]}] "
                "that contain neither 0 nor 1")
    bad = np.flatnonzero(miqp.lbA > miqp.ubA)
    if bad.size:
        return f"row {int(bad[0])} of A has lbA > ubA"
    zr = zero_rows(miqp) if zero is None else zero
    bad = np.flatnonzero(zr & ((miqp.lbA > FEAS_TOL) | (miqp.ubA < -FEAS_TOL)))
    if bad.size:
        return f"row {int(bad[0])} of A is all zeros but its bounds exclude 0"
    return ""


def within(values: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           tol: float = FEAS_TOL) -> np.ndarray:
    """Elementwise ``lower <= values <= upper`` up to ``tol * (1 + |bound|)``.

    Infinite bounds are never violated.  Works on the last axis, so ``values`` may
    hold one row per binary pattern.
    """
    return ((values >= lower - tol * (1.0 + np.abs(lower)))
            & (values <= upper + tol * (1.0 + np.abs(upper))))


@dataclass(frozen=True)
class QPResult:
    """Outcome of the continuous QP for one binary pattern.

    Attributes
    ----------
    status : Status
        ``OPTIMAL``, ``INFEASIBLE`` or ``SOLVER_ERROR``.
    x : numpy.ndarray or None
        All MIQP variables (binaries at the pattern), when optimal.
    cost : float
        Objective of the original MIQP at ``x`` (``inf`` otherwise).
    exitflag : int
        DAQP's exit flag (0 when no QP had to be solved).
    """

    status: Status
    x: np.ndarray | None = None
    cost: float = np.inf
    exitflag: int = 0

    @property
    def ok(self) -> bool:
        """True when ``x`` is an optimal point of the pattern's QP."""
        return self.status is Status.OPTIMAL


class FixedBinaryQP:
    """The convex QP in the continuous variables once every binary is fixed.

    With the binaries at ``b`` the MIQP becomes ``min 0.5 xc'Hcc xc + (fc + Hcb b)'xc``
    subject to ``lbA - Ab b <= Ac xc <= ubA - Ab b`` and the continuous bounds.  The DAQP
    workspace is set up once and only ``f`` and the row bounds change per pattern, so
    enumerating many patterns costs a few microseconds each.  A singular ``Hcc`` is
    handled by DAQP's proximal-point iterations (``eps_prox < 0``, automatic), which are
    exact for a QP without binaries.  Rows with no continuous coefficient are checked on
    ``b`` directly.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    settings : dict, optional
        DAQP settings (e.g. ``primal_tol``, ``iter_limit``).
    """

    def __init__(self, miqp: MIQP, settings: dict | None = None) -> None:
        self.miqp = miqp
        c, b = miqp.continuous, miqp.binary
        self.c, self.b = c, b
        A = miqp.A
        Ac, Ab = A[:, c], A[:, b]
        has_cont = np.any(Ac != 0.0, axis=1)
        self._logic = np.flatnonzero(~has_cont)
        self._rows = np.flatnonzero(has_cont)
        self._Ab_logic = Ab[self._logic]
        self._Ab_rows = Ab[self._rows]
        self._lbA, self._ubA = miqp.lbA[self._rows], miqp.ubA[self._rows]
        self._Hcb = miqp.H[np.ix_(c, b)]
        self._fc = miqp.f[c]
        nc = c.size
        self._nc = nc
        self._ubA_d, self._lbA_d = to_daqp_bounds(self._ubA), to_daqp_bounds(self._lbA)
        # Bound buffers handed to DAQP (the row part is rewritten for every pattern).
        self._bu = np.concatenate([to_daqp_bounds(miqp.ubx[c]), self._ubA_d])
        self._bl = np.concatenate([to_daqp_bounds(miqp.lbx[c]), self._lbA_d])
        self.model: daqp.Model | None = None
        self._setup_flag = 1
        self.solved = 0                    # QPs solved so far
        if nc:
            sense = np.zeros(nc + self._rows.size, dtype=np.intc)
            sense[:nc][miqp.lbx[c] == miqp.ubx[c]] = SENSE_EQUALITY
            sense[nc:][self._lbA == self._ubA] = SENSE_EQUALITY
            self._settings = dict(settings or {})
            self._data = (np.ascontiguousarray(miqp.H[np.ix_(c, c)]),
                          np.ascontiguousarray(Ac[self._rows]), sense)
            self._setup()

    def _setup(self) -> None:
        """(Re)build the DAQP workspace (also after a failure, to drop its state)."""
        Hcc, Ac, sense = self._data
        self.model = daqp.Model()
        if self._settings:
            self.model.settings = self._settings
        self._setup_flag, _ = self.model.setup(Hcc, self._fc.copy(), Ac, self._bu.copy(),
                                               self._bl.copy(), sense.copy())

    def _cold(self, f: np.ndarray) -> tuple[np.ndarray, int]:
        """Solve from scratch after a warm-started failure (cycling on degenerate QPs
        depends on the start and on the pivoting tolerance), trying DAQP's defaults, a
        larger pivot tolerance, then forced proximal iterations (exact for a QP without
        binaries)."""
        Hcc, Ac, sense = self._data
        exitflag, xc = EXIT_CYCLE, np.zeros(self._nc)
        for extra in ({}, {"pivot_tol": 1e-6}, {"eps_prox": 1e-4, "iter_limit": 100000}):
            xc, _, exitflag, _ = daqp.solve(Hcc, f, Ac, self._bu.copy(), self._bl.copy(),
                                            sense.copy(), **{**self._settings, **extra})
            if exitflag in (EXIT_OPTIMAL, EXIT_INFEASIBLE):
                break
        self._setup()
        return xc, exitflag

    def logic_ok(self, beta: np.ndarray) -> bool:
        """True when ``beta`` satisfies every row that involves only binaries."""
        if not self._logic.size:
            return True
        return bool(np.all(within(self._Ab_logic @ beta, self.miqp.lbA[self._logic],
                                  self.miqp.ubA[self._logic])))

    def solve(self, beta: np.ndarray) -> QPResult:
        """Solve the continuous QP with the binaries at ``beta`` (0/1 values, order of
        ``miqp.binary``).

        Returns
        -------
        QPResult
            ``INFEASIBLE`` when no continuous point fits, ``SOLVER_ERROR`` when DAQP
            fails (cycling, unbounded), else the optimal point and its exact cost.
        """
        beta = np.asarray(beta, float)
        if not self.logic_ok(beta):
            return QPResult(Status.INFEASIBLE)
        self.solved += 1
        x = np.empty(self.miqp.n)
        x[self.b] = beta
        if self.model is None:
            return QPResult(Status.OPTIMAL, x, objective(self.miqp, x), 0)
        if self._setup_flag < 0:
            return QPResult(Status.SOLVER_ERROR, exitflag=int(self._setup_flag))
        shift = self._Ab_rows @ beta
        self._bu[self._nc:] = self._ubA_d - shift
        self._bl[self._nc:] = self._lbA_d - shift
        f = self._fc + self._Hcb @ beta
        self.model.update(f=f, bupper=self._bu, blower=self._bl)
        xc, _, exitflag, _ = self.model.solve()
        if exitflag < 0 and exitflag != EXIT_INFEASIBLE:
            xc, exitflag = self._cold(f)
        if exitflag == EXIT_INFEASIBLE:
            return QPResult(Status.INFEASIBLE, exitflag=exitflag)
        if exitflag not in (EXIT_OPTIMAL, EXIT_SOFT_OPTIMAL, EXIT_OPTIMAL_INEXACT):
            return QPResult(Status.SOLVER_ERROR, exitflag=exitflag)
        x[self.c] = xc
        if exitflag != EXIT_OPTIMAL and not feasible(self.miqp, x):
            return QPResult(Status.SOLVER_ERROR, exitflag=exitflag)
        return QPResult(Status.OPTIMAL, x, objective(self.miqp, x), exitflag)


def feasible(miqp: MIQP, x: np.ndarray, tol: float = FEAS_TOL) -> bool:
    """True when ``x`` satisfies bounds, rows and integrality within ``tol`` (scaled)."""
    x = np.asarray(x, float)
    if x.shape != (miqp.n,) or not np.all(np.isfinite(x)):
        return False
    if not np.all(within(x, miqp.lbx, miqp.ubx, tol)):
        return False
    if miqp.m and not np.all(within(miqp.A @ x, miqp.lbA, miqp.ubA, tol)):
        return False
    xb = x[miqp.binary]
    return bool(np.all(np.minimum(np.abs(xb), np.abs(xb - 1.0)) <= tol))


def round_binaries(miqp: MIQP, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The binary values of ``x`` rounded to 0/1 and kept within their integer bounds."""
    return np.clip(np.rint(np.asarray(x, float)[miqp.binary]), lo, hi)


def polish(qp: FixedBinaryQP, x: np.ndarray | None, lo: np.ndarray,
           hi: np.ndarray) -> QPResult | None:
    """Re-solve the continuous part exactly for the binary pattern of ``x``.

    Returns ``None`` when ``x`` is ``None``; otherwise the QP result (which may be
    ``INFEASIBLE`` if the pattern of ``x`` was only feasible within a solver's loose
    tolerance).
    """
    if x is None:
        return None
    return qp.solve(round_binaries(qp.miqp, x, lo, hi))


def evaluate_guess(qp: FixedBinaryQP, guess: np.ndarray | None, lo: np.ndarray,
                   hi: np.ndarray) -> QPResult | None:
    """Exact QP for a guessed binary pattern (a warm start), or ``None`` if unusable.

    The guess is rounded to 0/1; a guess outside the binaries' bounds, or whose QP is
    infeasible, gives ``None`` (warm starts may be infeasible).
    """
    if guess is None:
        return None
    beta = np.rint(np.asarray(guess, float).reshape(-1))
    if beta.size != lo.size or np.any(beta < lo) or np.any(beta > hi):
        return None
    res = qp.solve(beta)
    return res if res.ok else None


def objective(miqp: MIQP, x: np.ndarray) -> float:
    """``miqp.objective(x)`` for a float array ``x`` of shape (n,), with fewer temporaries
    (the same value: scaling by 0.5 after the products is exact)."""
    return float(0.5 * (x @ miqp.H @ x) + miqp.f @ x + miqp.c)


#: Layouts of ``MIQP.modes`` per ``binary_stage`` (stage rows and columns of each binary).
_MODE_LAYOUTS: dict[tuple[str, bytes], tuple[np.ndarray, np.ndarray, np.ndarray,
                                             tuple[int, int]] | None] = {}


def mode_layout(stage: np.ndarray):
    """Where :meth:`MIQP.modes` puts each binary, for ``binary_stage`` ``stage``:
    ``(positions kept, rows, columns, shape)``, or ``None`` for one row of all binaries
    (cached)."""
    key = (stage.dtype.str, stage.tobytes())
    try:
        return _MODE_LAYOUTS[key]
    except KeyError:
        pass
    layout = None
    if stage.size and np.any(stage >= 0):
        keep = np.flatnonzero(stage >= 0)
        stages, rows = np.unique(stage[keep], return_inverse=True)
        count = np.zeros(stages.size, int)
        cols = np.empty(keep.size, int)
        for k, r in enumerate(rows.reshape(-1)):
            cols[k] = count[r]
            count[r] += 1
        layout = (keep, rows.reshape(-1), cols, (stages.size, int(count.max())))
    if len(_MODE_LAYOUTS) >= 64:
        _MODE_LAYOUTS.clear()
    _MODE_LAYOUTS[key] = layout
    return layout


def modes(miqp: MIQP, x: np.ndarray, xb: np.ndarray | None = None) -> np.ndarray:
    """``miqp.modes(x)``, with the stage layout cached per ``binary_stage``; ``xb`` may
    give ``x[miqp.binary]`` already rounded."""
    xb = np.rint(x[miqp.binary]).astype(int) if xb is None else xb.astype(int)
    layout = mode_layout(np.asarray(miqp.binary_stage))
    if layout is None:
        return xb.reshape(1, -1)
    keep, rows, cols, shape = layout
    out = np.zeros(shape, int)
    out[rows, cols] = xb[keep]
    return out


def make_solution(miqp: MIQP, status: Status, x: np.ndarray | None = None, *,
                  nodes: int = 0, backend: str = "", message: str = "",
                  cost: float | None = None, copy: bool = True) -> Solution:
    """A :class:`Solution` with the cost of the original MIQP recomputed at ``x``.

    Without a solution status (infeasible, error, time limit without incumbent) the
    point is dropped and the cost is ``inf``.  ``cost`` may pass the cost at ``x``
    already computed (by :func:`objective`); ``copy=False`` hands over ``x`` (a float
    array of shape (n,) that the caller no longer uses).
    """
    if x is None or not status.has_solution:
        return Solution(status, nodes=int(nodes), backend=backend, message=message)
    x = np.array(x, float) if copy else x
    return new_solution(status, objective(miqp, x) if cost is None else cost, x,
                        modes(miqp, x), int(nodes), backend, message)


def best_of(*results: QPResult | None) -> QPResult | None:
    """The optimal result with the lowest cost among ``results`` (``None`` if none)."""
    ok = [r for r in results if r is not None and r.ok]
    return min(ok, key=lambda r: r.cost) if ok else None
