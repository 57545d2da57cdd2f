"""Certificates on every answer: what the registry checks after any backend.

A backend's status is a claim.  :func:`certify` turns it into what the toolbox itself
established, recorded in :class:`~toolbox.solution.Certificate`:

* **a point** (``OPTIMAL``, ``TIME_LIMIT_FEASIBLE``): its residual on every bound and
  row and the integrality of its binaries are measured, and the QP of its binary
  pattern is re-solved with a certificate (:class:`~.common.PatternQP`; a backend that
  already did so hands its check over).  A better point of the same pattern replaces
  the backend's; a point that no feasible point of its pattern confirms is a wrong
  answer, and the problem is solved again along the exact path (``bnb``).
* **infeasible**: never reported on one solver's word.  HiGHS decides the
  mixed-integer feasibility problem (``scipy.optimize.milp``, zero objective); for the
  ``highs`` backend's own claim the toolbox's ``bnb`` decides; a claim that carries the
  toolbox's own proof (``cbnb``: Farkas certificates checked on every branch of its tree,
  :data:`PROOF_OF_INFEASIBILITY`) stands on that proof.  If the confirmation
  finds a feasible point, the problem is solved along the exact path and the
  certificate says what was corrected.
* other statuses (time limit without a point, solver errors) carry no point and are
  passed on.

What each status then guarantees is written in docs/design.md ("What a status means").
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..miqp import MIQP
from ..solution import Certificate, Solution, Status
from ._solution import evolve
from .common import PatternQP, binary_bounds, round_binaries
from .qp import FEAS_TOL, violation

#: Backends whose search is exact by construction over certified QPs.
EXACT_SEARCH = {
    "bnb": "the toolbox's branch and bound over certified QPs (proven bounds)",
    "enumeration": "exact enumeration of the admissible patterns over certified QPs",
    "cbnb": "the toolbox's stage-wise branch and bound in C over DAQP QPs, every prune "
            "proven (KKT lower bounds, checked Farkas certificates)",
}
#: What the other backends' searches prove, by their own account.
SEARCH = {
    "daqp": "DAQP 0.11 branch and bound (its own bounds; fixed variables substituted, "
            "binaries regularised exactly)",
    "gurobi": "Gurobi branch and bound (MIPGap 1e-9)",
    "bonmin": "Bonmin B-BB (NLP branch and bound; exact for convex problems)",
    "highs": "HiGHS branch and cut (mip_rel_gap 0)",
}


def residuals(miqp: MIQP, x: np.ndarray) -> tuple[float, float]:
    """``(primal residual, integrality)`` of ``x``: the largest bound or row violation
    relative to ``1 + |bound|``, and the largest distance of a binary from 0/1."""
    primal = violation(x, miqp.lbx, miqp.ubx)
    if miqp.m:
        primal = max(primal, violation(miqp.A @ x, miqp.lbA, miqp.ubA))
    xb = x[miqp.binary]
    integ = float(np.max(np.minimum(np.abs(xb), np.abs(xb - 1.0)), initial=0.0))
    return primal, integ


def certify(miqp: MIQP, sol: Solution, *, exact=None) -> Solution:
    """The solution with its :class:`~toolbox.solution.Certificate` (see the module).

    Parameters
    ----------
    miqp : MIQP
        The problem the backend solved.
    sol : Solution
        The backend's answer (``sol.backend`` names it).
    exact : callable, optional
        ``exact(miqp) -> Solution`` used when an answer is found wrong (default: the
        ``bnb`` backend).
    """
    if exact is None:
        exact = _bnb
    search = EXACT_SEARCH.get(sol.backend) or SEARCH.get(sol.backend, sol.backend)
    if sol.status.has_solution:
        return _certify_point(miqp, sol, search, exact)
    if sol.status is Status.INFEASIBLE:
        return _certify_infeasible(miqp, sol, search, exact)
    return replace(sol, certificate=Certificate(search=search,
                                                evidence="no point to check"))


#: Backends of the toolbox whose compiled code measures the residuals of its own point on
#: the MIQP's arrays (as :func:`residuals` does; tests/test_cbnb.py compares the two), so
#: the registry does not measure them again.
MEASURED_RESIDUALS = frozenset({"cbnb"})


#: The largest residual of a point whose leaf certificate the registry takes: ten times
#: the QPs' feasibility tolerance (:data:`~.qp.FEAS_TOL`), above what rounding the
#: binaries to 0/1 adds to a certified leaf.  A larger one refutes the certificate.
LEAF_PRIMAL_TOL = 10.0 * FEAS_TOL


def _certify_point(miqp: MIQP, sol: Solution, search: str, exact) -> Solution:
    given = sol.certificate
    x = sol.x
    # (math.isfinite: the same test on these scalars, without NumPy's call overhead)
    if given is not None and math.isfinite(given.leaf_gap):
        if sol.backend in MEASURED_RESIDUALS and math.isfinite(given.primal_residual) \
                and math.isfinite(given.integrality):
            if given.primal_residual <= LEAF_PRIMAL_TOL:
                return sol if given.search else evolve(
                    sol, certificate=evolve(given, search=search))
            return _refuted_leaf(miqp, sol, exact, given.primal_residual)
        primal, integ = residuals(miqp, x)
        if primal > LEAF_PRIMAL_TOL:
            return _refuted_leaf(miqp, sol, exact, primal)
        return evolve(sol, certificate=evolve(given, primal_residual=primal,
                                              integrality=integ,
                                              search=given.search or search))
    lo, hi = binary_bounds(miqp)
    leaf = PatternQP(miqp).solve(round_binaries(miqp, x, lo, hi))
    if not leaf.ok:
        primal, _ = residuals(miqp, x)
        if sol.backend in EXACT_SEARCH:
            return replace(sol, status=Status.SOLVER_ERROR, x=np.zeros(0), cost=np.inf,
                           message=f"{sol.message}; its pattern QP could not be certified "
                           f"({leaf.evidence})",
                           certificate=Certificate(search=search, evidence=leaf.evidence))
        return _corrected(miqp, sol, exact, f"{sol.backend} claimed {sol.status.value} at "
                          f"a point with residual {primal:.2g} whose binary pattern has "
                          f"no certified feasible point ({leaf.evidence})")
    cost, point, evidence = sol.cost, x, f"pattern QP re-solved: {leaf.evidence}"
    if leaf.cost < sol.cost - 1e-9 * (1.0 + abs(sol.cost)) or not np.isfinite(sol.cost) \
            or residuals(miqp, x)[0] > residuals(miqp, leaf.x)[0]:
        cost, point = leaf.cost, leaf.x
        evidence += f"; the backend's point (cost {sol.cost:.10g}) was polished"
    primal, integ = residuals(miqp, point)
    cert = Certificate(primal, integ, leaf.kkt.gap, search, evidence)
    return replace(sol, x=point, cost=cost, modes=miqp.modes(point), certificate=cert)


def _refuted_leaf(miqp: MIQP, sol: Solution, exact, primal: float) -> Solution:
    """A point handed over with a leaf certificate that its residual refutes: a wrong
    answer (an exact search's is a solver error, see :func:`_corrected`)."""
    return _corrected(miqp, sol, exact, f"{sol.backend} claimed {sol.status.value} with a "
                      f"leaf certificate at a point of residual {primal:.2g} (above "
                      f"{LEAF_PRIMAL_TOL:g}): the certificate does not hold")


def _certify_infeasible(miqp: MIQP, sol: Solution, search: str, exact) -> Solution:
    if _proved_infeasible(sol):
        return sol
    if sol.backend == "highs":
        other = exact(miqp)
        if other.status is Status.INFEASIBLE:
            return replace(sol, certificate=Certificate(
                search=search, evidence="confirmed by the toolbox's bnb"))
        return _adopt(sol, other, "HiGHS reported infeasible, the toolbox's bnb found "
                      f"{other.status.value}")
    found, text = milp_feasibility(miqp)
    if found is None:
        return replace(sol, certificate=Certificate(search=search, evidence=text))
    if isinstance(found, str):             # HiGHS could not decide
        other = exact(miqp) if sol.backend not in EXACT_SEARCH else None
        if other is not None and other.status is Status.INFEASIBLE:
            return replace(sol, certificate=Certificate(
                search=search, evidence=f"{found}; confirmed by the toolbox's bnb"))
        if other is None:
            return replace(sol, status=Status.SOLVER_ERROR,
                           message=f"{sol.message}; infeasibility not confirmed ({found})",
                           certificate=Certificate(search=search, evidence=found))
        return _adopt(sol, other, f"{sol.backend} reported infeasible; {found}; the "
                      f"toolbox's bnb found {other.status.value}")
    return _corrected(miqp, sol, exact, f"{sol.backend} reported infeasible, but HiGHS "
                      "found a feasible point (scipy.optimize.milp)")


#: Backends whose "infeasible" comes with the toolbox's own proof, and how its
#: certificate's evidence starts: Farkas certificates checked by the toolbox on every
#: branch of a search that covers every admissible pattern (``cbnb``'s tree in C), or a
#: checked logic or fixed-row contradiction.  Such a claim is not taken on a solver's word,
#: so HiGHS's confirmation is not run; an answer handed to ``bnb`` has no such evidence.
PROOF_OF_INFEASIBILITY = {"cbnb": "proved infeasible by the compiled tree"}


def _proved_infeasible(sol: Solution) -> bool:
    prefix = PROOF_OF_INFEASIBILITY.get(sol.backend)
    cert = sol.certificate
    return bool(prefix) and cert is not None and cert.evidence.startswith(prefix)


def _corrected(miqp: MIQP, sol: Solution, exact, why: str) -> Solution:
    """Solve again along the exact path after a wrong answer."""
    if sol.backend in EXACT_SEARCH:
        return replace(sol, status=Status.SOLVER_ERROR, x=np.zeros(0), cost=np.inf,
                       message=f"{sol.message}; {why}",
                       certificate=Certificate(search=EXACT_SEARCH[sol.backend],
                                               evidence=why))
    return _adopt(sol, exact(miqp), why)


def _adopt(sol: Solution, other: Solution, why: str) -> Solution:
    """``other``'s answer, reported under ``sol``'s backend with what was corrected."""
    cert = other.certificate or Certificate()
    cert = replace(cert, corrected=why)
    return replace(other, backend=sol.backend, nodes=sol.nodes + other.nodes,
                   message=f"{why}; re-solved by the toolbox's bnb: {other.message}",
                   certificate=cert)


def _bnb(miqp: MIQP) -> Solution:
    from . import bnb

    return certify(miqp, replace(bnb.solve(miqp), backend="bnb"), exact=_no_exact)


def _no_exact(miqp: MIQP) -> Solution:      # the exact path itself found wrong
    return Solution(Status.SOLVER_ERROR, backend="bnb",
                    message="the exact path disagrees with its own certificate")


def milp_feasibility(miqp: MIQP, time_limit: float = 10.0):
    """Decide the mixed-integer feasibility of ``miqp``'s rows with HiGHS.

    Returns
    -------
    (None, evidence) when HiGHS proves infeasibility, ``(x, evidence)`` with a point
    that satisfies every row and bound within the toolbox's tolerance, or
    ``(str, evidence)`` when HiGHS could not decide (the string says why).
    """
    from scipy.optimize import Bounds, LinearConstraint, milp

    lo, hi = binary_bounds(miqp)
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    lbx[miqp.binary], ubx[miqp.binary] = lo, hi
    integrality = np.zeros(miqp.n)
    integrality[miqp.binary] = 1
    cons = [LinearConstraint(miqp.A, miqp.lbA, miqp.ubA)] if miqp.m else []
    res = milp(np.zeros(miqp.n), constraints=cons, bounds=Bounds(lbx, ubx),
               integrality=integrality, options={"time_limit": time_limit})
    if res.status == 2:
        return None, "infeasibility confirmed by HiGHS (scipy.optimize.milp)"
    if res.status == 0 and res.x is not None:
        x = np.asarray(res.x, float)
        x[miqp.binary] = np.rint(x[miqp.binary])
        return x, "HiGHS found a feasible point"
    why = f"HiGHS could not decide feasibility (milp status {res.status}: {res.message})"
    return why, why
