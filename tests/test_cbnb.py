"""The compiled stage-wise branch and bound (backend ``cbnb``) against the references.

* recorded manipulator MIQPs (the C tree runs on all of them): the same status and optimum
  as the Python ``bnb`` (the reference implementation of the same tree) and as DAQP's
  search; infeasibility confirmed by HiGHS;
* random strictly convex MIQPs with stage groups, logic rows, big-M rows and infeasible
  cases: the same optima as the independent reference (tests/independent, Clarabel);
* the persistent DAQP workspace against a fresh set-up for every QP, the nodes resumed
  from their parent's DAQP state against warm set-ups, the controller's memory against
  none, the tightened relaxation against ``bnb``'s: the same answers;
* the certificate: residuals measured in C equal the registry's, the infeasibility
  proof is the only claim that skips HiGHS's confirmation;
* budgets, hand-over to ``bnb``, refusals.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.reference import brute_force
from toolbox.backends import available_backends, backend_status, solve
from toolbox.backends.cbnb import SEARCH
from toolbox.backends.certify import certify, milp_feasibility, residuals
from toolbox.errors import BackendError
from toolbox.miqp import MIQP
from toolbox.solution import Certificate, Solution, Status

pytestmark = pytest.mark.skipif("cbnb" not in available_backends(),
                                reason=f"cbnb unavailable: {backend_status()['cbnb'][1]}")


def same_answer(a: Solution, b: Solution, rel: float = 1e-6) -> bool:
    if a.status is not b.status:
        return False
    return not a.ok or abs(a.cost - b.cost) <= rel * (1.0 + abs(b.cost))


def assert_same_solve(a: Solution, b: Solution, *context) -> None:
    """The same status and optimum (1e-9) and, with a point, the same modes."""
    assert same_answer(a, b, 1e-9), (*context, a, b)
    if a.ok:
        assert np.array_equal(a.modes, b.modes)


# ---------------------------------------------------------------- recorded MIQPs
@pytest.fixture(scope="module")
def recorded(yumi, paper):
    """The MIQPs of 8 s of the paper scenario (the hand enters at 1.5 s): the main
    problem of every step and the recovery problem where the main one was infeasible."""
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run

    rec, _ = record_run(yumi, paper, t_max=8.0)
    ctrl = HybridController(yumi)
    main = [ctrl.mpc.miqp(x0, p, previous=prev) for x0, p, prev in rec.step]
    recovery = [ctrl.recovery.miqp(x0, p, previous=prev) for x0, p, prev in rec.recovery]
    return main, recovery


def test_recording_has_every_kind_of_step(recorded):
    main, recovery = recorded
    assert len(main) >= 150 and len(recovery) >= 5
    kinds = {solve(q, "cbnb").status for q in main}
    assert kinds == {Status.OPTIMAL, Status.INFEASIBLE}


def test_recorded_miqps_equal_bnb_and_daqp(recorded):
    from toolbox.backends.cbnb import Memory

    mem = Memory()
    main, recovery = recorded
    several = 0
    for q in main + recovery:
        c = solve(q, "cbnb", memory=mem)
        assert c.certificate.search == SEARCH, c.message     # never handed over here
        b, d = solve(q, "bnb"), solve(q, "daqp")
        assert same_answer(c, b, 1e-8) and same_answer(c, d), (c, b, d)
        several += c.nodes > 1
        if c.ok:
            assert q.violation(c.x) <= 1e-6
            assert c.cost == pytest.approx(q.objective(c.x), rel=1e-12, abs=1e-12)
    assert several >= 1        # the tree branched somewhere


def test_infeasible_steps_are_proved_and_highs_agrees(recorded):
    main, _ = recorded
    infeasible = [q for q in main if solve(q, "cbnb").status is Status.INFEASIBLE]
    assert infeasible
    from toolbox.backends import cbnb

    for q in infeasible:
        raw, sol = cbnb.solve(q), solve(q, "cbnb")
        ev = sol.certificate.evidence
        if raw.certificate.evidence.startswith("claimed, not proved"):
            # DAQP's word at the root: the registry must have asked HiGHS
            assert "milp" in ev or "HiGHS" in ev, ev
        else:
            assert ev.startswith("proved infeasible by the compiled tree"), ev
        found, _ = milp_feasibility(q)
        assert found is None, "HiGHS found a point the tree called infeasible"


def test_residuals_measured_in_c_equal_the_registry(recorded):
    from toolbox.backends import cbnb

    for q in recorded[0][::5]:
        sol = cbnb.solve(q)
        if not sol.ok:
            continue
        primal, integ = residuals(q, sol.x)
        assert sol.certificate.primal_residual == pytest.approx(primal, abs=1e-14)
        assert sol.certificate.integrality == pytest.approx(integ, abs=1e-14)
        assert 0.0 <= sol.certificate.leaf_gap <= 1e-8 or abs(sol.certificate.leaf_gap) < 1e-12


def test_persistent_workspace_equals_fresh_setups(recorded):
    """Bounds-only DAQP updates (and warm starts from the parent's working set) give
    what a fresh DAQP set-up for every QP gives (the check on DAQP's update path)."""
    main, recovery = recorded
    for q in main + recovery:
        for opts in ({"tighten": False}, {}):
            a = solve(q, "cbnb", **opts)
            b = solve(q, "cbnb", fresh=True, **opts)
            assert_same_solve(a, b, opts)


def _tree_result(q: MIQP, *, warm_only: bool = False, cutoff: bool = True):
    """The C result of one compiled-tree solve (no memory, no warm start): its counts of
    QPs, resumed QPs, prunes, stops at the cutoff and DAQP iterations."""
    from toolbox.backends import cbnb

    call = cbnb._Call()
    call.load(q, None)
    return call.run(None, None, True, False, None, warm_only, False, cutoff)


def test_resumed_nodes_equal_warm_set_ups(recorded):
    """A node QP continued from its parent's DAQP state (the working set, multipliers and
    LDL factors kept per depth; the branched binaries entered as equalities) gives what
    forming every node's working set again from its parent's gives (``warm_only``), and
    on the recorded steps every QP below a root is answered that way.  Sabotages, each
    seen failing the count (the resumed QPs fail their KKT checks and are solved again
    warm, so the answers alone cannot tell): resume() puts back the snapshot's D but not
    its L; hot_switch() flips the sign of the upper bound's change in d; enter_equality()
    refuses every singular entry (117 of 161 resumed)."""
    main, recovery = recorded
    below, resumed = 0, 0
    for q in main + recovery:
        assert_same_solve(solve(q, "cbnb"), solve(q, "cbnb", warm_only=True))
        r, w = _tree_result(q), _tree_result(q, warm_only=True)
        below += r.nodes - 1
        resumed += r.resumed
        assert (w.nodes, w.resumed) == (r.nodes, 0)      # the same tree, nothing resumed
    assert below >= 100
    assert resumed >= 0.95 * below, (resumed, below)


def test_root_from_the_last_working_set_equals_daqps_root(recorded):
    """The root QP solved directly on the last root's working set (a controller's memory)
    and taken where its KKT check certifies it and it is integral, against DAQP's root
    (``root_daqp``): the same statuses, optima (1e-9), points, modes and QP counts over
    the recorded steps in order, and most optimal steps answered that way (where it is
    not taken, DAQP's root runs as before: both occur here).  Sabotages, each seen
    failing: the KKT check's primal test dropped (a working set that has lost a row
    gives an infeasible point, and a wrong optimum); the pivots' swaps left out of the
    multipliers' solve (the count: the checks refuse every vertex); the memory's
    root_answered never set (the count: nothing is tried)."""
    from toolbox.backends.cbnb import Memory

    main, _ = recorded
    mem, ref = Memory(), Memory()
    optimal, predicted = 0, 0
    for q in main:
        a = solve(q, "cbnb", memory=mem)
        taken = bool(mem.call.result.predicted)
        b = solve(q, "cbnb", memory=ref, root_daqp=True)
        assert not ref.call.result.predicted
        assert same_answer(a, b, 1e-9), (a, b)
        assert a.nodes == b.nodes
        if a.ok:
            optimal += 1
            predicted += taken
            assert np.array_equal(a.modes, b.modes)
            assert np.abs(a.x - b.x).max() <= 1e-9 * (1.0 + np.abs(b.x).max())
    assert optimal >= 100
    assert 0.5 * optimal <= predicted < optimal, (predicted, optimal)


def test_node_qps_stopped_at_the_incumbent_give_the_same_tree(recorded):
    """A node QP stopped once DAQP's bound reaches the incumbent's (its dual feasible
    iterate's bound proved by the KKT check) against every QP solved to its end
    (``cutoff=False``): the same statuses, optima (1e-9) and modes, the same trees (QPs,
    nodes pruned on their own bound), and on the recorded steps many of those prunes
    made at the cutoff, with fewer DAQP iterations.  Sabotages, each seen failing (the
    trees): the cutoff 1 below the incumbent's margin; the stopped iterate reported as
    DAQP's optimum; the cutoff without DAQP's offset 0.5 ||v||^2 and the KKT check's
    acceptance dropped.  (The offset dropped alone does not fail: the check refuses the
    stops it cannot prove and those nodes are solved to their end.)"""
    main, recovery = recorded
    stopped, iterations, iterations_ref = 0, 0, 0
    for q in main + recovery:
        assert_same_solve(solve(q, "cbnb"), solve(q, "cbnb", cutoff=False))
        r, ref = _tree_result(q), _tree_result(q, cutoff=False)
        assert (r.nodes, r.pruned_bound) == (ref.nodes, ref.pruned_bound)
        assert ref.cut_off == 0
        stopped += r.cut_off
        iterations += r.iterations
        iterations_ref += ref.iterations
    assert stopped >= 20, stopped
    assert iterations < iterations_ref


def test_memory_and_tightening_never_change_the_answer(recorded):
    from toolbox.backends.cbnb import Memory

    mem = Memory()
    tight, loose = 0, 0
    for q in recorded[0]:
        a = solve(q, "cbnb", memory=mem)
        b = solve(q, "cbnb", tighten=False)
        assert same_answer(a, b, 1e-9), (a, b)
        tight += a.nodes
        loose += b.nodes
    mem.reset()
    assert tight < loose        # the tighter relaxation needs fewer QPs


# ---------------------------------------------------------- random convex MIQPs
def random_convex_miqp(seed: int) -> MIQP:
    """Stages of (z1, z2, d1, d2): |z_i| <= 2 d_i (big-M rows), d1 + d2 <= 1, coupling
    rows over all variables, a strictly convex cost; some fixed binaries and singleton
    rows; about a fifth infeasible."""
    rng = np.random.default_rng(seed)
    S = int(rng.integers(1, 5))
    n = 4 * S
    M = rng.normal(size=(n, n))
    H = M @ M.T / n + 0.2 * np.eye(n)
    f = rng.normal(size=n) * 2.0
    rows, lo, hi = [], [], []
    binary, stage = [], []
    for s in range(S):
        z, d = 4 * s + np.arange(2), 4 * s + 2 + np.arange(2)
        binary += list(d)
        stage += [s, s]
        for zi, di in zip(z, d, strict=True):
            for sign in (1.0, -1.0):
                r = np.zeros(n)
                r[zi], r[di] = sign, -2.0
                rows.append(r), lo.append(-np.inf), hi.append(0.0)
        r = np.zeros(n)
        r[d] = 1.0
        rows.append(r), lo.append(-np.inf), hi.append(1.0)
    for _ in range(int(rng.integers(1, 4))):
        r = rng.normal(size=n)
        rows.append(r), lo.append(-np.inf), hi.append(float(rng.uniform(-2.5, 2.0)))
    if seed % 4 == 0:                  # a singleton row
        r = np.zeros(n)
        r[0] = 2.0
        rows.append(r), lo.append(-1.0), hi.append(np.inf)
    lbx, ubx = np.full(n, -3.0), np.full(n, 3.0)
    lbx[binary], ubx[binary] = 0.0, 1.0
    if seed % 5 == 0:                  # a binary fixed by its bounds
        ubx[binary[0]] = 0.0
    return MIQP(H=H, f=f, A=np.array(rows), lbA=np.array(lo), ubA=np.array(hi), lbx=lbx,
                ubx=ubx, binary=np.array(binary), c=float(rng.normal()),
                binary_stage=np.array(stage))


@pytest.fixture(scope="module")
def convex_cases():
    return [(seed, random_convex_miqp(seed)) for seed in range(60)]


def test_random_convex_miqps_equal_the_independent_reference(convex_cases):
    feasible = 0
    for seed, q in convex_cases:
        ref, _ = brute_force(q)
        sol = solve(q, "cbnb")
        assert sol.certificate.search == SEARCH, sol.message
        if np.isfinite(ref):
            feasible += 1
            assert sol.status is Status.OPTIMAL, (seed, sol.message)
            assert sol.cost == pytest.approx(ref, rel=1e-7, abs=1e-8), seed
        else:
            assert sol.status is Status.INFEASIBLE, (seed, sol.status, sol.message)
    assert 30 <= feasible < len(convex_cases)


def test_random_convex_fresh_memory_and_loose_agree(convex_cases):
    from toolbox.backends.cbnb import Memory

    mem = Memory()
    for seed, q in convex_cases:
        a = solve(q, "cbnb", memory=mem)
        for opts in ({"fresh": True}, {"tighten": False}, {"fresh": True, "tighten": False},
                     {"warm_only": True}, {"warm_only": True, "tighten": False},
                     {"cutoff": False}):
            assert same_answer(a, solve(q, "cbnb", **opts), 1e-9), (seed, opts)


# ------------------------------------------------------------ known answers
def tiny() -> MIQP:
    """min (z - 1.5)^2 + 0.5 d^2 ... over one stage: z in [-3, 3], |z| <= 2 d, d in {0, 1}:
    d = 0 forces z = 0 (cost 2.25), d = 1 gives z = 1.5 at cost 0.5: optimum 0.5."""
    H = np.diag([2.0, 1.0])
    f = np.array([-3.0, 0.0])
    A = np.array([[1.0, -2.0], [-1.0, -2.0]])
    return MIQP(H=H, f=f, c=2.25, A=A, lbA=np.full(2, -np.inf), ubA=np.zeros(2),
                lbx=np.array([-3.0, 0.0]), ubx=np.array([3.0, 1.0]), binary=np.array([1]),
                binary_stage=np.array([0]))


def test_tiny_known_optimum():
    sol = solve(tiny(), "cbnb")
    assert sol.status is Status.OPTIMAL
    assert sol.cost == pytest.approx(0.5, abs=1e-12)
    assert sol.x == pytest.approx([1.5, 1.0], abs=1e-12)


def test_logic_rows_without_pattern_are_a_proof():
    q = tiny()
    q = MIQP(H=q.H, f=q.f, c=q.c, A=np.vstack([q.A, [0.0, 1.0]]),
             lbA=np.append(q.lbA, 0.5), ubA=np.append(q.ubA, 0.6), lbx=q.lbx, ubx=q.ubx,
             binary=q.binary, binary_stage=q.binary_stage)
    sol = solve(q, "cbnb")          # 0.5 <= d <= 0.6 admits neither 0 nor 1
    assert sol.status is Status.INFEASIBLE
    assert "admit no 0/1 pattern" in sol.message


def test_unproved_infeasibility_is_confirmed_by_highs():
    """Only a claim with the tree's proof skips the confirmation: a forged one without it
    goes to HiGHS, which refutes it (an exact search found wrong is a solver error, never
    a silent answer), while a proved claim stands (sabotage of the acceptance rule)."""
    q = tiny()
    forged = Solution(Status.INFEASIBLE, backend="cbnb", message="forged",
                      certificate=Certificate(evidence="no proof"))
    refuted = certify(q, forged)
    assert refuted.status is Status.SOLVER_ERROR
    assert "HiGHS found a feasible point" in refuted.message
    proved = Solution(Status.INFEASIBLE, backend="cbnb", message="proved",
                      certificate=Certificate(evidence="proved infeasible by the compiled "
                                              "tree: ..."))
    assert certify(q, proved).status is Status.INFEASIBLE      # the trust boundary


def test_node_limit_gives_a_limit_status(recorded):
    q = next(q for q in recorded[0] if solve(q, "cbnb", tighten=False).nodes > 3)
    sol = solve(q, "cbnb", tighten=False, node_limit=2)
    assert sol.status in (Status.TIME_LIMIT_FEASIBLE, Status.TIME_LIMIT_NO_INCUMBENT)
    assert sol.nodes <= 2 and "node limit" in sol.message
    if sol.ok:
        assert q.violation(sol.x) <= 1e-6


def test_singular_problems_go_to_bnb():
    from problems import bemporad_morari
    from toolbox.mpc import HybridMPC

    s = bemporad_morari.system()
    q = HybridMPC(s, bemporad_morari.cost(s), 3).miqp(np.array([1.0, 0.0]))
    sol = solve(q, "cbnb")
    assert "not strictly convex" in sol.message and "bnb" in sol.certificate.search
    assert sol.cost == pytest.approx(1.50111586, abs=5e-9)


def test_refusals_name_the_fix():
    q = tiny()
    with pytest.raises(BackendError, match="unknown option"):
        solve(q, "cbnb", eps_prox=1.0)
    with pytest.raises(BackendError, match="memory must be a cbnb.Memory"):
        solve(q, "cbnb", memory=object())


def test_unavailable_without_a_compiler(monkeypatch):
    from toolbox.backends import native as _native

    monkeypatch.setattr(_native, "compiler", lambda: None)
    ok, why = _native.status()
    assert not ok and "C compiler" in why


# ------------------------------------------------- the tree's Farkas acceptance
def c_farkas(A, lo, hi, lb, ub, y) -> tuple[bool, np.ndarray]:
    """The compiled tree's check of row weights ``y`` (and the weights it accepted)."""
    from toolbox.backends import native as _native

    arrs = [np.ascontiguousarray(a, float) for a in (A, lo, hi, lb, ub, y)]
    ok = _native.library().hmpc_farkas_check(A.shape[1], A.shape[0],
                                             *(a.ctypes.data for a in arrs))
    assert ok in (0, 1)
    return bool(ok), arrs[5]


def independent_margin(A, lo, hi, lb, ub, y) -> float:
    from tests.independent.certificates import BoxQP, farkas_margin

    qp = BoxQP(np.eye(A.shape[1]), np.zeros(A.shape[1]), 0.0, A, lo, hi, lb, ub)
    s = qp.row_scale()
    return farkas_margin(qp, np.maximum(y, 0.0) * s, np.maximum(-y, 0.0) * s)


def test_farkas_known_proof_and_refusals():
    """x1 + x2 >= 3 on [0, 1]^2: weight -1 on the row proves it; +1 or 0 prove nothing,
    nor does -1 once x2 has no upper bound."""
    A, lo, hi = np.array([[1.0, 1.0]]), np.array([3.0]), np.array([np.inf])
    lb, ub = np.zeros(2), np.ones(2)
    assert c_farkas(A, lo, hi, lb, ub, np.array([-1.0]))[0]
    for y in ([1.0], [0.0], [-1e-3]):
        ok, _ = c_farkas(A, lo, hi, lb, ub, np.array(y))
        assert ok == (y == [-1e-3]), y            # any negative multiple is a proof
    assert not c_farkas(A, lo, hi, lb, np.array([1.0, np.inf]), np.array([-1.0]))[0]


def test_farkas_acceptance_is_sound_on_random_weights():
    """Every accepted weight vector proves infeasibility by the independent margin; no
    weights are accepted on systems with a known feasible point; weights with a clear
    margin are accepted (sabotage: accepting DAQP's word, i.e. any weights, fails)."""
    rng = np.random.default_rng(7)
    accepted = rejected_feasible = 0
    for _ in range(400):
        n, m = int(rng.integers(1, 6)), int(rng.integers(1, 6))
        A = rng.normal(size=(m, n))
        lb, ub = -rng.uniform(0.5, 2, n), rng.uniform(0.5, 2, n)
        feasible = rng.random() < 0.5
        if feasible:
            x = rng.uniform(lb, ub)
            lo, hi = A @ x - rng.uniform(0, 1, m), A @ x + rng.uniform(0, 1, m)
        else:
            lo = rng.normal(size=m) * 3
            hi = lo + rng.uniform(0, 1, m)
        lo[rng.random(m) < 0.2] = -np.inf
        y = rng.normal(size=m)
        y[(y < 0) & ~np.isfinite(lo)] = 0.0         # weights on a side that exists
        ok, used = c_farkas(A, lo, hi, lb, ub, y.copy())
        margin = independent_margin(A, lo, hi, lb, ub, used)
        if ok:
            accepted += 1
            assert not feasible and margin > 0.0
        elif feasible:
            rejected_feasible += 1
        if independent_margin(A, lo, hi, lb, ub, y) > 1e-6:
            assert ok
    assert accepted >= 20 and rejected_feasible >= 100


def test_root_claims_go_to_highs_at_n10(yumi, paper):
    """At N = 10 DAQP's direction often proves nothing at an infeasible root; the tree
    then returns DAQP's claim without the least-violation QP (which took up to 0.2 s), and
    the registry confirms it with HiGHS (sabotage: the claim carrying the proof's wording
    skips the confirmation, and this test fails)."""
    from problems.manipulator import ControllerConfig
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run
    from toolbox.backends import cbnb

    cfg = ControllerConfig(N=10)
    rec, _ = record_run(yumi, paper, cfg, t_max=4.0)
    ctrl = HybridController(yumi, cfg)
    claims = 0
    for x0, p, prev in rec.step:
        q = ctrl.mpc.miqp(x0, p, previous=prev)
        raw = cbnb.solve(q)
        if raw.status is not Status.INFEASIBLE or \
                not raw.certificate.evidence.startswith("claimed, not proved"):
            continue
        claims += 1
        sol = solve(q, "cbnb")
        assert sol.status is Status.INFEASIBLE
        assert sol.certificate.evidence.startswith("infeasibility confirmed by HiGHS")
    assert claims >= 1
