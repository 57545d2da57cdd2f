"""Certificates on every answer, the certified QP, and the DAQP defects worked around.

Each test here is a sabotage of one link of the chain of trust, checked to be caught:
a backend that flips "optimal" to "infeasible", one that returns a point of a wrong
binary pattern, DAQP's branch and bound failing; and the certified QP against
independent LP/QP answers (HiGHS through SciPy, hand-derived optima).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import toolbox.backends as backends
import toolbox.backends.daqp as daqp_backend
from problems.bemporad_morari import cost as bm_cost
from problems.bemporad_morari import system as bm_system
from toolbox.backends import solve
from toolbox.backends.certify import certify, milp_feasibility
from toolbox.backends.qp import farkas_certificate, solve_qp
from toolbox.miqp import MIQP
from toolbox.mpc import HybridMPC
from toolbox.solution import Solution, Status


def _bm(formulation: str, horizon: int = 3) -> HybridMPC:
    s = bm_system()
    return HybridMPC(s, bm_cost(s), horizon, formulation=formulation)


# ------------------------------------------------------------------------ the cases
def test_condensed_region_boundary_gives_the_true_optimum():
    """hmpc solve problems/bemporad_morari.py --horizon 3 --x0=0,4 reported 31.036416;
    the optimum is 28.563158 (enumeration, bonmin, gurobi and an independent QP agree)."""
    mpc = _bm("condensed")
    for name in ("daqp", "bnb", "enumeration"):
        sol = mpc.solve([0.0, 4.0], backend=name)
        assert sol.status is Status.OPTIMAL
        assert sol.cost == pytest.approx(28.563157515, rel=1e-8)
    for x0, expected in (((0.0, 6.0), 66.731136), ((0.0, -6.0), 68.760704)):
        sol = mpc.solve(x0, backend="daqp")          # reported infeasible before
        assert sol.status is Status.OPTIMAL and sol.cost == pytest.approx(expected, rel=1e-7)


def test_sparse_daqp_is_right_and_the_same_every_call():
    """The sparse form from x0 = (-4, 0), N = 3 was 'infeasible' 17 times out of 20."""
    mpc = _bm("sparse")
    answers = {(s.status, round(s.cost, 10), tuple(np.rint(s.x[mpc.qp.binary])))
               for s in (mpc.solve([-4.0, 0.0]) for _ in range(20))}
    assert len(answers) == 1
    status, cost, _ = answers.pop()
    assert status is Status.OPTIMAL and cost == pytest.approx(25.0885264449, rel=1e-9)


@pytest.mark.bonmin
def test_bonmin_crash_is_a_status_not_a_dead_interpreter():
    """bonmin sparse from (-6, -4), N = 3 segfaulted the interpreter (CbcModel cleanup
    after an internal Bonmin error); now it runs in a worker and answers."""
    sol = _bm("sparse").solve([-6.0, -4.0], backend="bonmin")
    assert sol.status is Status.OPTIMAL
    exact = _bm("sparse").solve([-6.0, -4.0], backend="bnb")
    assert sol.cost == pytest.approx(exact.cost, rel=1e-7)


@pytest.mark.bonmin
def test_a_crashing_bonmin_worker_is_reported(monkeypatch):
    """A worker that dies with a segmentation fault on every attempt gives SOLVER_ERROR
    with the signal named, and the next solve starts a fresh, working worker."""
    import subprocess
    import sys

    import toolbox.backends.bonmin as bon

    def segfaulting(self):
        self.stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "import os, signal, sys; sys.stdin.buffer.read(8); "
             "os.kill(os.getpid(), signal.SIGSEGV)"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        return self.proc

    monkeypatch.setattr(bon._Worker, "_start", segfaulting)
    sol = _bm("condensed").solve([1.0, 0.0], backend="bonmin")
    assert sol.status is Status.SOLVER_ERROR
    assert "worker died" in sol.message and "SIGSEGV" in sol.message
    assert sol.message.count("worker died") == len(bon.VARIANTS)
    monkeypatch.undo()
    bon._WORKER.stop()
    assert _bm("condensed").solve([1.0, 0.0], backend="bonmin").status is Status.OPTIMAL


# ------------------------------------------------------------------------ sabotages caught
def test_a_false_infeasible_is_corrected(monkeypatch):
    """DAQP's search sabotaged to say 'infeasible' on a feasible problem: the registry's
    HiGHS check finds a feasible point and the exact path answers."""
    def infeasible(prob, settings):
        return np.zeros(prob.qp.n), np.zeros(0), -1, 3

    from tests.test_backends import reference, stage_mpc

    q = stage_mpc(np.random.default_rng(4))       # strictly convex: DAQP's search runs
    cost, _ = reference(q)
    assert np.isfinite(cost)
    monkeypatch.setattr(daqp_backend, "_branch_and_bound", infeasible)
    sol = solve(q, "daqp")
    assert sol.status is Status.OPTIMAL and sol.cost == pytest.approx(cost, rel=1e-7)
    assert "HiGHS found a feasible point" in sol.certificate.corrected
    assert sol.backend == "daqp"


def _wrong_region(x0=(1.0, 0.0)) -> MIQP:
    """BM99 from x1 > 0 with the stage-0 region forced to x1 <= 0: infeasible."""
    s = bm_system()
    q = HybridMPC(s, bm_cost(s), 3, presolve=False).miqp(list(x0))
    lbx, ubx = q.lbx.copy(), q.ubx.copy()
    d0, d1 = q.binary[0], q.binary[1]
    ubx[d0], lbx[d1] = 0.0, 1.0
    return q.with_bounds(lbx, ubx)


def test_a_true_infeasible_is_confirmed():
    bad = _wrong_region()
    for name in ("daqp", "bnb", "enumeration"):
        sol = solve(bad, name)
        assert sol.status is Status.INFEASIBLE
        assert "confirmed by HiGHS" in sol.certificate.evidence or \
            "has an empty box" in sol.message or "no binary" in sol.message


def test_a_wrong_pattern_is_caught_and_re_solved():
    """A backend's 'optimal' point of a binary pattern that has no feasible point is
    not passed on: the exact path answers."""
    s = bm_system()
    q = HybridMPC(s, bm_cost(s), 3, presolve=False).miqp([1.0, 0.0])
    good = solve(q, "bnb")
    x = good.x.copy()
    x[q.binary[:2]] = 1.0 - x[q.binary[:2]]      # stage 0 in the region x1 <= 0
    fake = Solution(Status.OPTIMAL, cost=0.0, x=x, backend="gurobi", message="sabotaged")
    fixed = certify(q, fake)
    assert fixed.status is Status.OPTIMAL
    assert fixed.cost == pytest.approx(good.cost, rel=1e-9)
    assert "no certified feasible point" in fixed.certificate.corrected


def test_a_suboptimal_continuous_part_is_polished():
    """The right binaries with a poor continuous part: the pattern QP is re-solved."""
    q = _bm("condensed").miqp([1.0, 0.0])
    good = solve(q, "bnb")
    x = good.x.copy()
    c = q.continuous
    x[c] = 0.5 * x[c]
    fake = Solution(Status.OPTIMAL, cost=q.objective(x), x=x, backend="gurobi")
    fixed = certify(q, fake)
    assert fixed.cost == pytest.approx(good.cost, rel=1e-9)
    assert "polished" in fixed.certificate.evidence
    assert fixed.certificate.primal_residual <= 1e-9 < q.violation(fake.x)


@pytest.mark.parametrize("backend", ["cbnb", "bnb"])
def test_a_leaf_certificate_at_an_infeasible_point_is_refuted(backend):
    """A point handed over with a leaf certificate (the backend's own KKT check, as cbnb
    and bnb give) is not taken on that word when the point violates a row: the registry
    reads cbnb's residual measured in C, or measures bnb's point, and an exact search's
    answer becomes a solver error, never a silent point.  (A sabotage of cbnb's tree that
    drops the primal test of a root answered from the last working set gave points with
    residuals up to 3.6e-3 and cost 8.0 for a true 12.06; the tree's own test was then the
    only guard.)  The same certificate on the right point stands."""
    from toolbox.solution import Certificate

    q = _bm("condensed").miqp([1.0, 0.0])
    good = solve(q, "bnb")
    x = good.x.copy()
    x[q.continuous] += 0.1
    assert q.violation(x) > 1e-3
    for point, wrong in ((x, True), (good.x, False)):
        cert = Certificate(q.violation(point), 0.0, 0.0, "a search", "its leaf's KKT check")
        claim = Solution(Status.OPTIMAL, cost=q.objective(point), x=point, backend=backend,
                         message="claimed", certificate=cert)
        out = certify(q, claim)
        if wrong:
            assert out.status is Status.SOLVER_ERROR, out
            assert "the certificate does not hold" in out.message
        else:
            assert out.status is Status.OPTIMAL and out.cost == pytest.approx(good.cost)


def test_daqp_hands_over_when_its_search_fails(monkeypatch):
    """DAQP cycling: the toolbox's bnb answers under daqp's name, saying why."""
    monkeypatch.setattr(daqp_backend, "_branch_and_bound",
                        lambda prob, settings: (np.zeros(prob.qp.n), np.zeros(0), -2, 4))
    rng = np.random.default_rng(0)
    from tests.test_backends import reference, stage_mpc

    q = stage_mpc(rng)
    cost, _ = reference(q)
    sol = solve(q, "daqp")
    assert sol.status is Status.OPTIMAL and sol.cost == pytest.approx(cost, rel=1e-7)
    assert "cycling" in sol.message and "bnb" in sol.message


def test_daqp_never_runs_its_search_on_a_singular_continuous_hessian(monkeypatch):
    """Zero-curvature continuous directions (sparse form) go to bnb: DAQP's proximal
    branch and bound reads uninitialised memory."""
    called = []
    monkeypatch.setattr(daqp_backend, "_branch_and_bound",
                        lambda *a: called.append(1) or (_ for _ in ()).throw(AssertionError))
    sol = _bm("sparse").solve([-4.0, 0.0], backend="daqp")
    assert not called and sol.status is Status.OPTIMAL
    assert "zero-curvature" in sol.message


def test_every_answer_carries_a_certificate(backend):
    for x0 in ((1.0, 0.0), (0.0, 4.0)):
        sol = _bm("condensed").solve(x0, backend=backend)
        cert = sol.certificate
        assert cert is not None and cert.primal_residual <= 1e-6
        assert cert.integrality == 0.0 and cert.leaf_gap <= 1e-8
        assert cert.search and cert.evidence
        assert sol.to_dict()["certificate"]["leaf_gap"] is not None


# ------------------------------------------------------------------------ the certified QP
def _random_lp(rng, n=6, m=8):
    A = rng.normal(size=(m, n))
    x0 = rng.uniform(-1, 1, n)
    lbA, ubA = A @ x0 - rng.uniform(0, 1, m), A @ x0 + rng.uniform(0, 1, m)
    return A, lbA, ubA, -2 * np.ones(n), 2 * np.ones(n), rng.normal(size=n)


def test_qp_on_lps_matches_highs():
    rng = np.random.default_rng(7)
    for _ in range(20):
        A, lbA, ubA, lbx, ubx, f = _random_lp(rng)
        res = solve_qp(np.zeros((f.size, f.size)), f, A, lbA, ubA, lbx, ubx)
        ref = linprog(f, A_ub=np.vstack([A, -A]), b_ub=np.r_[ubA, -lbA],
                      bounds=list(zip(lbx, ubx, strict=True)), method="highs")
        assert res.ok and res.cost == pytest.approx(ref.fun, rel=1e-7, abs=1e-8)
        assert res.lower_bound <= ref.fun + 1e-9


def test_qp_lower_bound_is_valid_on_singular_qps():
    """The proven lower bound never exceeds the true optimum (here known in closed form:
    min 0.5 x1^2 + x2 over x1 + x2 >= b, x in [0, 2]^2 is at x1 = 1 for b in [1, 3])."""
    for b in np.linspace(1.0, 3.0, 9):
        res = solve_qp(np.diag([1.0, 0.0]), np.array([0.0, 1.0]), np.array([[1.0, 1.0]]),
                       np.array([b]), np.array([np.inf]), np.zeros(2), 2 * np.ones(2))
        true = 0.5 + (b - 1.0)
        assert res.ok and res.cost == pytest.approx(true, abs=1e-8)
        assert res.lower_bound <= true + 1e-12


def test_infeasible_qps_come_with_a_checked_farkas_certificate():
    rng = np.random.default_rng(3)
    proved = 0
    for _ in range(20):
        A, lbA, ubA, lbx, ubx, f = _random_lp(rng)
        lbA[0] = ubA[0] = np.abs(A[0]).sum() * 2 + 1.0   # unreachable within the box
        res = solve_qp(np.eye(f.size), f, A, lbA, ubA, lbx, ubx)
        assert res.status is Status.INFEASIBLE
        proved += "Farkas" in res.evidence
    assert proved >= 15
    # the certificate check itself refuses weights that prove nothing
    A, lbA, ubA, lbx, ubx, _ = _random_lp(rng)
    assert farkas_certificate(A, lbA, ubA, lbx, ubx, rng.normal(size=A.shape[0])) <= 0


def test_milp_feasibility_decides_both_ways():
    q = _bm("condensed").miqp([1.0, 0.0])
    x, text = milp_feasibility(q)
    assert isinstance(x, np.ndarray) and q.violation(x) <= 1e-6
    none, text = milp_feasibility(_wrong_region())
    assert none is None and "HiGHS" in text


def test_fixed_variables_are_substituted_before_daqp():
    """A binary fixed by presolve (bounds [0, 0]) has no curvature: left in, it sent
    DAQP 0.11 into its proximal branch and bound (uninitialised memory)."""
    q = _bm("sparse").miqp([-4.0, 0.0])
    fixed = q.binary[q.lbx[q.binary] == q.ubx[q.binary]]
    assert fixed.size                             # presolve fixed region 0 at stage 0
    prob = daqp_backend.daqp_problem(q)
    assert not np.isin(fixed, prob.qp.free).any()
    assert np.all(np.diag(prob.H)[prob.binary] > 0)


def test_registry_lists_the_exact_backends():
    assert {"daqp", "bnb", "enumeration"} <= set(backends.available_backends())
    assert "bnb" in backends.BACKENDS


def test_bnb_node_limit_is_a_deterministic_budget():
    from tests.test_backends import big_random

    q = big_random(1, nb=16)
    a = solve(q, "bnb", node_limit=7)
    b = solve(q, "bnb", node_limit=7)
    assert a.status in (Status.TIME_LIMIT_FEASIBLE, Status.TIME_LIMIT_NO_INCUMBENT)
    assert a.status is b.status and a.nodes == b.nodes == 7
    assert (not a.ok) or np.array_equal(a.x, b.x)
    with pytest.raises(Exception, match="node_limit"):
        solve(q, "bnb", node_limit=0)


def test_miqp_without_binaries_is_a_qp():
    q = MIQP(H=np.eye(2), f=np.array([-1.0, -1.0]), A=np.array([[1.0, 1.0]]),
             lbA=np.array([-np.inf]), ubA=np.array([1.0]), lbx=-np.ones(2), ubx=np.ones(2),
             binary=np.zeros(0, int))
    for name in ("daqp", "bnb", "enumeration"):
        sol = solve(q, name)
        assert sol.status is Status.OPTIMAL and sol.cost == pytest.approx(-0.75)


def test_a_new_backend_is_one_file_and_one_registration(monkeypatch):
    """The protocol: a module (tests/one_file_backend.py) and `register`; the registry
    checks and certifies its answers like any other backend's."""
    from toolbox.backends import BACKENDS, BackendInfo, register
    from toolbox.errors import BackendError

    monkeypatch.setattr(backends, "BACKENDS", dict(BACKENDS))
    info = BackendInfo("tests.one_file_backend", "numpy", "pip install numpy",
                       "exhaustive search, for a test")
    register("exhaustive", info)
    with pytest.raises(BackendError, match="already registered"):
        register("exhaustive", info)
    q = _bm("condensed").miqp([0.0, 4.0])
    sol = solve(q, "exhaustive")
    assert sol.status is Status.OPTIMAL and sol.cost == pytest.approx(28.563157515, rel=1e-9)
    assert sol.backend == "exhaustive" and sol.certificate.leaf_gap <= 1e-8
    assert "exhaustive" in backends.available_backends()


def test_node_limit_is_a_budget_every_backend_keeps_the_same_way():
    """A node budget gives the same answer on every call (no clock involved): backends
    with a node option stop there; DAQP's search, which has none, is solved to the end
    and an over-budget search becomes a limit status."""
    from tests.test_backends import reference, stage_mpc

    q = stage_mpc(np.random.default_rng(8))
    cost, x = reference(q)
    full = solve(q, "daqp")
    assert full.status is Status.OPTIMAL and full.nodes > 2
    answers = {(s.status, s.cost) for s in (solve(q, "daqp", node_limit=2) for _ in range(5))}
    assert answers == {(Status.TIME_LIMIT_NO_INCUMBENT, np.inf)}
    warm = solve(q, "daqp", node_limit=2, warm_start=x[q.binary])
    assert warm.status is Status.TIME_LIMIT_FEASIBLE
    assert warm.cost == pytest.approx(cost, rel=1e-7)
    assert solve(q, "daqp", node_limit=full.nodes).status is Status.OPTIMAL
    limited = solve(q, "bnb", node_limit=2)
    assert limited.nodes == 2 and limited.status in (Status.TIME_LIMIT_FEASIBLE,
                                                     Status.TIME_LIMIT_NO_INCUMBENT)
    with pytest.raises(Exception, match="node_limit must be a positive integer"):
        solve(q, "daqp", node_limit=0)
    mpc = _bm("condensed")
    assert mpc.solve([0.0, 4.0], node_limit=1).status is Status.TIME_LIMIT_NO_INCUMBENT


def test_qp_without_daqp_is_still_certified(monkeypatch):
    """DAQP cycling on every variant (seen on degenerate leaves of random_hybrid seeds 88
    and 112): HiGHS decides feasibility and the toolbox's active-set iterations find the
    optimum, checked; infeasible QPs are still proved so."""
    import toolbox.backends.qp as qpmod

    monkeypatch.setattr(qpmod, "_daqp",
                        lambda qp, settings: (np.zeros(qp.n), np.zeros(qp.n + qp.A.shape[0]),
                                              -2))
    rng = np.random.default_rng(12)
    for _ in range(10):
        A, lbA, ubA, lbx, ubx, f = _random_lp(rng)
        M = rng.normal(size=(f.size, 3))
        H = M @ M.T                                  # singular PSD
        res = solve_qp(H, f, A, lbA, ubA, lbx, ubx)
        monkeypatch.undo()
        ref = solve_qp(H, f, A, lbA, ubA, lbx, ubx)
        monkeypatch.setattr(qpmod, "_daqp",
                            lambda qp, settings: (np.zeros(qp.n),
                                                  np.zeros(qp.n + qp.A.shape[0]), -2))
        assert res.ok and ref.ok and "active-set" in res.evidence
        assert res.cost == pytest.approx(ref.cost, rel=1e-7, abs=1e-9)
    A, lbA, ubA, lbx, ubx, f = _random_lp(rng)
    lbA[0] = ubA[0] = np.abs(A[0]).sum() * 2 + 1.0
    assert solve_qp(np.eye(f.size), f, A, lbA, ubA, lbx, ubx).status is Status.INFEASIBLE
