"""Pieces every MIQP backend shares (public: a new backend is one file built on these).

* :func:`binary_bounds`, :func:`trivial_infeasibility`, :func:`feasible`,
  :func:`round_binaries` — reading an :class:`~toolbox.miqp.MIQP`;
* :class:`PatternQP` — the convex QP left once every binary is fixed, solved with a
  certificate (:mod:`toolbox.backends.qp`);
* :func:`relaxation` — the QP of a branch-and-bound node (some binaries fixed, the
  others relaxed to [0, 1]) whose certified lower bound is valid for every leaf below;
* :class:`Deadline`, :func:`make_solution`, :func:`modes`.

Every backend reports the cost of the *original* MIQP at the point it returns; the
registry then certifies the answer (:mod:`toolbox.backends.certify`).
"""

from __future__ import annotations

import time

import numpy as np

from ..miqp import MIQP
from ..solution import Certificate, Solution, Status
from ._solution import new_solution
from .qp import FEAS_TOL, ConvexQP, QPResult, solve_convex, within

__all__ = ["Deadline", "binary_bounds", "trivial_infeasibility", "feasible",
           "round_binaries", "PatternQP", "relaxation", "make_solution", "modes",
           "objective", "BINARY_CURVATURE", "leaf_certificate", "best_of"]

#: Curvature ``eps/2 (x^2 - x)`` put on relaxed binaries, relative to the largest
#: diagonal entry of H.  The term is zero at 0 and 1 (no integer point changes cost) and
#: non-positive on [0, 1] (relaxations stay lower bounds); it makes the relaxation
#: strictly convex in the binaries.  Measured: DAQP's answers on BM99 were the same from
#: 1e-6 to 1; 1e-4 keeps the rows of DAQP's transformed problem well balanced.
BINARY_CURVATURE = 1e-4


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
    with no integer in it gives ``lo > hi`` (reported as infeasible).
    """
    b = miqp.binary
    lb, ub = miqp.lbx[b], miqp.ubx[b]
    if not ((lb >= 0.0) & (ub <= 1.0) & (lb <= ub)).all():
        miqp.check_binaries()              # raises with the message (NaN bounds pass)
    lo, hi = np.ceil(lb - 1e-9), np.floor(ub + 1e-9)
    empty = lb > ub                        # infeasible: keep lo > hi within [0, 1]
    lo[empty], hi[empty] = 1.0, 0.0
    return lo, hi


def trivial_infeasibility(miqp: MIQP, lo: np.ndarray, hi: np.ndarray) -> str:
    """Why the MIQP is infeasible before any solve (an empty box, a binary with no
    integer value, an empty row interval, a zero row whose bounds exclude 0), or ``""``."""
    bad = np.flatnonzero(miqp.lbx > miqp.ubx)
    if bad.size:
        i = int(bad[0])
        return f"variable {miqp.label(i)} has an empty box [{miqp.lbx[i]}, {miqp.ubx[i]}]"
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(miqp.binary[bad[0]])
        return (f"binary {miqp.label(i)} has bounds [{miqp.lbx[i]}, {miqp.ubx[i]}] "
                "that contain neither 0 nor 1")
    bad = np.flatnonzero(miqp.lbA > miqp.ubA)
    if bad.size:
        return f"row {int(bad[0])} of A has lbA > ubA"
    zero = ~miqp.A.any(axis=1) if miqp.m else np.zeros(0, bool)
    bad = np.flatnonzero(zero & ((miqp.lbA > FEAS_TOL) | (miqp.ubA < -FEAS_TOL)))
    if bad.size:
        return f"row {int(bad[0])} of A is all zeros but its bounds exclude 0"
    return ""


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


def objective(miqp: MIQP, x: np.ndarray) -> float:
    """``0.5 x'Hx + f'x + c`` of the original MIQP."""
    return float(0.5 * (x @ miqp.H @ x) + miqp.f @ x + miqp.c)


class PatternQP:
    """The continuous QP of an MIQP once every binary is fixed, solved with a
    certificate (KKT check, Farkas certificate or HiGHS, see :mod:`.qp`).

    Parameters
    ----------
    miqp : MIQP
        The problem.
    settings : dict, optional
        DAQP settings for the QPs.
    """

    def __init__(self, miqp: MIQP, settings: dict | None = None) -> None:
        self.miqp = miqp
        self.settings = dict(settings or {})
        self.solved = 0                    # QPs solved so far

    def solve(self, beta: np.ndarray) -> QPResult:
        """The certified QP with the binaries at ``beta`` (0/1 values, order of
        ``miqp.binary``); its ``x`` holds every variable, its cost is the MIQP's."""
        q = self.miqp
        lbx, ubx = q.lbx.copy(), q.ubx.copy()
        lbx[q.binary] = ubx[q.binary] = np.asarray(beta, float)
        self.solved += 1
        return solve_convex(ConvexQP.from_data(q.H, q.f, q.c, q.A, q.lbA, q.ubA, lbx, ubx),
                            self.settings)

    def guess(self, warm_start: np.ndarray | None, lo: np.ndarray,
              hi: np.ndarray) -> QPResult | None:
        """The certified QP of a guessed pattern (a warm start, rounded), or ``None``
        when the guess is outside the binaries' bounds or its QP is not feasible."""
        if warm_start is None:
            return None
        beta = np.rint(np.asarray(warm_start, float).reshape(-1))
        if beta.size != lo.size or np.any(beta < lo) or np.any(beta > hi):
            return None
        res = self.solve(beta)
        return res if res.ok else None

    def polish(self, x: np.ndarray | None, lo: np.ndarray, hi: np.ndarray) -> QPResult | None:
        """The certified QP of the binary pattern of ``x`` (``None`` without ``x``)."""
        if x is None:
            return None
        return self.solve(round_binaries(self.miqp, x, lo, hi))


def relaxation(miqp: MIQP, lo: np.ndarray, hi: np.ndarray,
               settings: dict | None = None, curvature: float = BINARY_CURVATURE
               ) -> QPResult:
    """The certified relaxation with the binaries within ``[lo, hi]`` (fixed where
    ``lo == hi``, relaxed to [0, 1] elsewhere).

    The relaxed binaries get ``eps/2 (x^2 - x)`` (:data:`BINARY_CURVATURE`), so the
    result's :attr:`~.qp.QPResult.lower_bound` is a proven lower bound on every
    completion of the fixed binaries.  The returned cost and point are those of the
    regularised relaxation (equal to the MIQP's at an integral point).
    """
    b = miqp.binary
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    lbx[b], ubx[b] = lo, hi
    H, f = miqp.H, miqp.f
    relaxed = b[lo < hi]
    if relaxed.size and curvature > 0.0:
        eps = curvature * max(1.0, float(np.abs(np.diag(H)).max(initial=0.0)))
        H = H.copy()
        f = f.copy()
        H[relaxed, relaxed] += eps
        f[relaxed] -= 0.5 * eps
    return solve_convex(ConvexQP.from_data(H, f, miqp.c, miqp.A, miqp.lbA, miqp.ubA, lbx,
                                           ubx), settings)


#: Layouts of ``MIQP.modes`` per ``binary_stage`` (stage rows and columns of each binary).
_MODE_LAYOUTS: dict[tuple[str, bytes], tuple | None] = {}


def mode_layout(stage: np.ndarray):
    """Where :meth:`MIQP.modes` puts each binary, for ``binary_stage`` ``stage``:
    ``(positions kept, rows, columns, shape, plain)``, or ``None`` for one row of all
    binaries; ``plain`` when that is the binaries in their order, reshaped (every binary
    has a stage, stage by stage, the same number each)."""
    key = (stage.dtype.str, stage.tobytes())
    if key in _MODE_LAYOUTS:
        return _MODE_LAYOUTS[key]
    layout = None
    if stage.size and np.any(stage >= 0):
        keep = np.flatnonzero(stage >= 0)
        stages, rows = np.unique(stage[keep], return_inverse=True)
        count = np.zeros(stages.size, int)
        cols = np.empty(keep.size, int)
        for k, r in enumerate(rows.reshape(-1)):
            cols[k] = count[r]
            count[r] += 1
        rows, shape = rows.reshape(-1), (stages.size, int(count.max()))
        plain = keep.size == stage.size and keep.size == shape[0] * shape[1] and \
            bool(np.all(rows * shape[1] + cols == np.arange(keep.size)))
        layout = (keep, rows, cols, shape, plain)
    if len(_MODE_LAYOUTS) >= 64:
        _MODE_LAYOUTS.clear()
    _MODE_LAYOUTS[key] = layout
    return layout


def modes(miqp: MIQP, x: np.ndarray) -> np.ndarray:
    """``miqp.modes(x)``: the binaries of ``x`` as (stages, binaries per stage)."""
    xb = np.rint(x[miqp.binary]).astype(int)
    layout = mode_layout(np.asarray(miqp.binary_stage))
    if layout is None:
        return xb.reshape(1, -1)
    keep, rows, cols, shape, plain = layout
    if plain:
        return xb.reshape(shape)
    out = np.zeros(shape, int)
    out[rows, cols] = xb[keep]
    return out


def make_solution(miqp: MIQP, status: Status, x: np.ndarray | None = None, *,
                  nodes: int = 0, backend: str = "", message: str = "",
                  cost: float | None = None) -> Solution:
    """A :class:`Solution` with the cost of the original MIQP recomputed at ``x``.

    Without a solution status (infeasible, error, time limit without incumbent) the
    point is dropped and the cost is ``inf``.
    """
    if x is None or not status.has_solution:
        return Solution(status, nodes=int(nodes), backend=backend, message=message)
    x = np.array(x, float)
    return new_solution(status, objective(miqp, x) if cost is None else cost, x,
                        modes(miqp, x), int(nodes), backend, message)


def leaf_certificate(leaf: QPResult) -> Certificate:
    """The part of a certificate a backend fills itself when its answer is a certified
    pattern QP (the registry adds the residuals)."""
    return Certificate(leaf_gap=leaf.kkt.gap if leaf.kkt is not None else float("nan"),
                       evidence=f"pattern QP: {leaf.evidence}")


def best_of(*results: QPResult | None) -> QPResult | None:
    """The optimal result with the lowest cost among ``results`` (``None`` if none)."""
    ok = [r for r in results if r is not None and r.ok]
    return min(ok, key=lambda r: r.cost) if ok else None
