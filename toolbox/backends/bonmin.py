"""Bonmin backend: CasADi's ``nlpsol('bonmin')`` with the ``discrete`` option.

Only the B-BB algorithm (NLP-based branch and bound, Ipopt at every node) is used:
B-QG and B-Hyb were measured to report success on answers up to 37 % above the optimum.
The NLP ``f = 0.5 x'Hx + f'x + c``, ``g = A x`` is built with SX once per call.  Bonmin
is general but slow (hundreds of ms per manipulator step): a reference, not the
real-time backend.  Its output is silenced (CasADi writes it to ``sys.stdout``, which is
redirected during the call; not thread safe).  The continuous part of its answer is
re-solved exactly for the binary pattern found, since Ipopt stops at ~1e-8.

``integer_tolerance`` is left at Bonmin's default: at 1e-9 Bonmin was seen to branch
forever, ignoring its time limit.
"""

from __future__ import annotations

import contextlib
import io
import re

import numpy as np

from ..errors import BackendError
from ..miqp import MIQP
from ..solution import Solution, Status
from . import _qp
from ._qp import Deadline, FixedBinaryQP, make_solution

NAME = "bonmin"
#: Bonmin options always set (others can be passed as ``**options``).
DEFAULT_OPTIONS = {
    "algorithm": "B-BB",
    "print_level": 0, "bb_log_level": 0, "nlp_log_level": 0, "fp_log_level": 0,
    "lp_log_level": 0, "milp_log_level": 0, "oa_log_level": 0, "sb": "yes",
    # Prune only nodes that cannot improve by more than this (default 1e-5 misses
    # optima closer than that).
    "cutoff_decr": 1e-9,
    "allowable_gap": 0.0, "allowable_fraction_gap": 0.0,
}
#: Tried in turn when Bonmin stops with "Uncaught error in Bonmin": seen during
#: branching on degenerate problems with Ipopt's default treatment of fixed variables
#: (each variant also failed on some problem the others solved).
RETRY_OPTIONS = ({}, {"fixed_variable_treatment": "make_constraint"},
                 {"fixed_variable_treatment": "relax_bounds"})
_NLP_LINE = re.compile(r"^NLP0014I", re.MULTILINE)


def is_available() -> tuple[bool, str]:
    """Whether CasADi was built with its bonmin plugin."""
    import casadi as ca

    if not ca.has_nlpsol("bonmin"):
        return False, "this CasADi build has no bonmin plugin"
    return True, f"casadi {ca.__version__} with bonmin"


def _nlp(miqp: MIQP):
    import casadi as ca

    x = ca.SX.sym("x", miqp.n)
    H, f = ca.DM(miqp.H), ca.DM(miqp.f)
    obj = 0.5 * ca.mtimes([x.T, H, x]) + ca.mtimes(f.T, x) + miqp.c
    g = ca.mtimes(ca.DM(miqp.A), x) if miqp.m else ca.SX(0, 1)
    return {"x": x, "f": obj, "g": g}


def solve(miqp: MIQP, *, time_limit: float | None = None,
          warm_start: np.ndarray | None = None, **options) -> Solution:
    """Solve ``miqp`` with Bonmin's B-BB.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    time_limit : float, optional
        Wall-clock budget, s (``bonmin.time_limit``; CasADi's setup is not counted by
        Bonmin).
    warm_start : numpy.ndarray, optional
        Guess of the binaries; its exact continuous QP gives the starting point ``x0``.
    **options
        Bonmin/Ipopt options, e.g. ``node_limit``, ``tol``.  ``algorithm`` other than
        ``"B-BB"`` is refused.

    Returns
    -------
    Solution
        ``nodes`` is the number of NLP relaxations Bonmin solved (counted from its log).
    """
    import casadi as ca

    algo = str(options.get("algorithm", "B-BB"))
    if algo.upper() != "B-BB":
        raise BackendError(f"bonmin backend: algorithm {algo!r} is refused — B-QG and "
                           "B-Hyb returned answers up to 37 % above the optimum; use B-BB")
    deadline = Deadline(time_limit)
    lo, hi = _qp.binary_bounds(miqp)
    why = _qp.trivial_infeasibility(miqp, lo, hi)
    if why:
        return make_solution(miqp, Status.INFEASIBLE, backend=NAME, message=why)
    qp = FixedBinaryQP(miqp)            # for the warm start and for polishing
    guess = _qp.evaluate_guess(qp, warm_start, lo, hi)

    bon = {**DEFAULT_OPTIONS, **options, "algorithm": "B-BB"}
    if time_limit is not None:
        bon["time_limit"] = max(deadline.remaining(), 1e-3)
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    lbx[miqp.binary], ubx[miqp.binary] = lo, hi
    discrete = np.zeros(miqp.n, bool)
    discrete[miqp.binary] = True
    if guess is not None:
        x0 = guess.x
    else:
        x0 = np.clip(np.zeros(miqp.n), lbx, ubx)
    for k, extra in enumerate(RETRY_OPTIONS):
        log = io.StringIO()
        with contextlib.redirect_stdout(log):
            try:
                solver = ca.nlpsol("miqp_bonmin", "bonmin", _nlp(miqp),
                                   {"discrete": discrete.tolist(), "print_time": False,
                                    "bonmin": {**bon, **extra}})
            except RuntimeError as exc:
                raise BackendError(f"bonmin backend: CasADi refused the options {options}: "
                                   f"{str(exc).strip()[-300:]}") from exc
            try:
                out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=miqp.lbA, ubg=miqp.ubA)
                break
            except RuntimeError as exc:
                error = str(exc).strip()[-300:]
        if k + 1 == len(RETRY_OPTIONS) or deadline.expired():
            return make_solution(miqp, Status.SOLVER_ERROR, backend=NAME,
                                 message=f"bonmin failed ({k + 1} attempts): {error}")
        if time_limit is not None:
            bon["time_limit"] = max(deadline.remaining(), 1e-3)
    stats = solver.stats()
    nodes = len(_NLP_LINE.findall(log.getvalue()))
    ret = str(stats.get("return_status", "Unknown"))
    x = np.asarray(out["x"], float).reshape(-1)

    if ret == "SUCCESS":
        found = _qp.best_of(_qp.polish(qp, x, lo, hi), guess)
        if found is None:
            return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                                 message="bonmin reported success, but its binary pattern "
                                 "has no feasible continuous point")
        return make_solution(miqp, Status.OPTIMAL, found.x, nodes=nodes, backend=NAME,
                             message="bonmin B-BB: SUCCESS")
    if ret == "INFEASIBLE":
        return make_solution(miqp, Status.INFEASIBLE, nodes=nodes, backend=NAME,
                             message="bonmin B-BB: INFEASIBLE")
    if ret == "LIMIT_EXCEEDED":
        found = _qp.best_of(_qp.polish(qp, x, lo, hi) if _qp.feasible(miqp, x) else None,
                            guess)
        status = Status.TIME_LIMIT_NO_INCUMBENT if found is None else \
            Status.TIME_LIMIT_FEASIBLE
        return make_solution(miqp, status, None if found is None else found.x,
                             nodes=nodes, backend=NAME,
                             message="bonmin B-BB: LIMIT_EXCEEDED (time or node limit)")
    hint = "; give the continuous variables finite bounds" \
        if ret == "CONTINUOUS_UNBOUNDED" else ""
    return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                         message=f"bonmin B-BB: {ret}{hint}")
