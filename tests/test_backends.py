"""Tests of the MIQP backends against hand-derived optima and brute force.

The reference (:func:`reference`) is independent of the backends' code: it is
:mod:`tests.independent`, which enumerates every 0/1 assignment, skips those that violate
a row involving only binaries, solves each continuous QP with Clarabel and accepts it only
with its own KKT certificate, and proves infeasibility with Farkas weights from an own
phase-1 LP and ``scipy.optimize.milp``.
"""

from __future__ import annotations

import numpy as np
import pytest

import toolbox.backends as backends
from tests.independent import reference as independent_reference
from toolbox.backends import BACKENDS, BackendInfo, available_backends, solve
from toolbox.errors import (
    BackendError,
    BackendNotInstalledError,
    DimensionError,
    NotBinaryError,
)
from toolbox.miqp import MIQP
from toolbox.solution import Status

REL = 1e-6
ABS = 1e-7
LIMITS = (Status.TIME_LIMIT_FEASIBLE, Status.TIME_LIMIT_NO_INCUMBENT)


# --------------------------------------------------------------------------- reference
def reference(q: MIQP) -> tuple[float, np.ndarray | None]:
    """Certified brute-force optimum over all 0/1 assignments (``inf`` when infeasible)."""
    ref = independent_reference(q)
    assert ref.status != "undecided", f"the reference could not decide: {ref.evidence}"
    return (ref.cost, ref.x) if ref.status == "optimal" else (np.inf, None)


# --------------------------------------------------------------------------- problems
def two_variable(bonus: float = 2.0) -> MIQP:
    """min (x - 3)^2 + bonus*d  s.t.  x <= 1 + 4 d.

    d = 0: x = 1, cost 4;  d = 1: x = 3, cost ``bonus``.
    """
    return MIQP(H=np.diag([2.0, 0.0]), f=np.array([-6.0, bonus]), c=9.0,
                A=np.array([[1.0, -4.0]]), lbA=np.array([-np.inf]), ubA=np.array([1.0]),
                lbx=np.array([-10.0, 0.0]), ubx=np.array([10.0, 1.0]), binary=np.array([1]))


def knapsack() -> MIQP:
    """max 10 a + 13 b + 7 c + 8 d  s.t.  3a + 4b + 2c + 3d <= 7: optimum {a, b}, 23."""
    return MIQP(H=np.zeros((4, 4)), f=-np.array([10.0, 13.0, 7.0, 8.0]),
                A=np.array([[3.0, 4.0, 2.0, 3.0]]), lbA=np.array([-np.inf]),
                ubA=np.array([7.0]), lbx=np.zeros(4), ubx=np.ones(4), binary=np.arange(4))


def split(reward: float) -> MIQP:
    """min x1^2 + x2^2 - reward*d  s.t.  x1 + x2 = 1 + d.

    d = 0: x = (1/2, 1/2), cost 1/2;  d = 1: x = (1, 1), cost 2 - reward.
    """
    return MIQP(H=2 * np.eye(3) * np.array([1, 1, 0]), f=np.array([0.0, 0.0, -reward]),
                A=np.array([[1.0, 1.0, -1.0]]), lbA=np.array([1.0]), ubA=np.array([1.0]),
                lbx=np.array([-5.0, -5.0, 0.0]), ubx=np.array([5.0, 5.0, 1.0]),
                binary=np.array([2]))


# (problem, optimal cost, optimal binaries)
KNOWN = {
    "two_variable_on": (two_variable(2.0), 2.0, [1]),
    "two_variable_off": (two_variable(5.0), 4.0, [0]),
    "knapsack": (knapsack(), -23.0, [1, 1, 0, 0]),
    "split_off": (split(0.9), 0.5, [0]),
    "split_on": (split(1.6), 0.4, [1]),
}


def random_miqp(rng: np.random.Generator, *, infeasible: bool = False) -> MIQP:
    """A small MIQP: 2-3 stages of two binaries (at most one on per stage), 3-6
    continuous variables in [-3, 3], one or two equality rows, a few inequality rows
    coupling binaries and continuous variables; H = G G' of random rank (singular on
    the binaries and, sometimes, on continuous directions)."""
    stages = int(rng.integers(2, 4))
    nb, nc = 2 * stages, int(rng.integers(3, 7))
    n = nb + nc
    G = rng.normal(size=(n, int(rng.integers(max(2, nc - 1), n + 1))))
    G[:nb] *= rng.random() < 0.5              # often no curvature on the binaries
    H = G @ G.T / n
    f = rng.normal(size=n) * 2
    rows, lo, hi = [], [], []
    for s in range(stages):                   # d1 + d2 <= 1
        e = np.zeros(n)
        e[2 * s: 2 * s + 2] = 1.0
        rows.append(e), lo.append(-np.inf), hi.append(1.0)
    for _ in range(int(rng.integers(1, 3))):  # equalities on continuous + binaries
        e = np.zeros(n)
        e[nb:] = rng.normal(size=nc)
        e[:nb] = rng.normal(size=nb) * (rng.random(nb) < 0.5)
        rows.append(e)
        rhs = float(rng.normal()) * 0.5
        lo.append(rhs), hi.append(rhs)
    for _ in range(int(rng.integers(2, 5))):  # inequalities
        e = rng.normal(size=n)
        width = 0.2 if infeasible else 1.0 + rng.random()
        center = rng.normal() * (3.0 if infeasible else 0.5)
        rows.append(e), lo.append(center - width), hi.append(center + width)
    if rng.random() < 0.3:                    # at least one mode on somewhere
        e = np.zeros(n)
        e[:nb] = 1.0
        rows.append(e), lo.append(1.0), hi.append(np.inf)
    lbx = np.r_[np.zeros(nb), -3.0 * np.ones(nc)]
    ubx = np.r_[np.ones(nb), 3.0 * np.ones(nc)]
    return MIQP(H=0.5 * (H + H.T), f=f, c=float(rng.normal()), A=np.array(rows),
                lbA=np.array(lo), ubA=np.array(hi), lbx=lbx, ubx=ubx, binary=np.arange(nb),
                binary_stage=np.repeat(np.arange(stages), 2), binary_names=("d1", "d2"))


def _bank(count: int, *, infeasible: bool, seed: int) -> list[tuple[MIQP, float]]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = random_miqp(rng, infeasible=infeasible)
        cost, _ = reference(q)
        if np.isfinite(cost) != infeasible:
            out.append((q, cost))
    return out


FEASIBLE = _bank(60, infeasible=False, seed=1)
INFEASIBLE = _bank(12, infeasible=True, seed=2)


def stage_mpc(rng: np.random.Generator, horizon: int = 5, joints: int = 4) -> MIQP:
    """A condensed hybrid-MPC step shaped like the manipulator's: per stage (d1, d2)
    with d1 + d2 <= 1 and the hard input z with big-M rows |z| <= M d2 (3^5 = 243
    sequences, 20 continuous variables), tracking cost and clearance rows."""
    per = 2 + joints
    n, ts, big_m = per * horizon, 0.05, 0.5
    u_nom, u_dodge = rng.uniform(-3, 3, (2, horizon, joints))
    Q = np.zeros((horizon, joints, n))
    r = np.zeros((horizon, joints))
    q0, v0 = rng.uniform(-1, 1, joints), rng.uniform(-0.5, 0.5, joints)
    qf = q0 + rng.uniform(-0.5, 0.5, joints)
    for k in range(horizon):
        r[k] = q0 + (k + 1) * ts * v0
        for i in range(k + 1):
            w = (k + 1 - i - 0.5) * ts**2
            r[k] += w * u_nom[i]
            Q[k, :, per * i] += w * (u_dodge[i] - u_nom[i])
            Q[k, :, per * i + 1] -= w * u_nom[i]
            Q[k, :, per * i + 2: per * (i + 1)] += w / ts * np.eye(joints)
    H = sum(4 * Q[k].T @ Q[k] for k in range(horizon))
    f = sum(4 * Q[k].T @ (r[k] - qf) for k in range(horizon))
    f[0::per] += 1.0
    f[1::per] += 1.5
    for k in range(horizon):
        z = slice(per * k + 2, per * (k + 1))
        H[z, z] += 2e-3 / ts**2 * np.eye(joints)
    rows, hi = [], []
    for k in range(horizon):
        e = np.zeros(n)
        e[per * k: per * k + 2] = 1.0
        rows.append(e), hi.append(1.0)
        for j in range(joints):
            for sgn in (1.0, -1.0):
                e = np.zeros(n)
                e[per * k + 2 + j], e[per * k + 1] = sgn, -big_m
                rows.append(e), hi.append(0.0)
    for _ in range(3):
        nrm = rng.normal(size=joints)
        nrm /= np.linalg.norm(nrm)
        for k in range(horizon):
            rows.append(nrm @ Q[k]), hi.append(rng.uniform(0, 0.05) - nrm @ (r[k] - q0))
    ubx = np.tile(np.r_[1.0, 1.0, big_m * np.ones(joints)], horizon)
    lbx = np.tile(np.r_[0.0, 0.0, -big_m * np.ones(joints)], horizon)
    binary = np.array([per * k + j for k in range(horizon) for j in range(2)])
    return MIQP(H=0.5 * (H + H.T), f=f, A=np.array(rows), lbA=np.full(len(hi), -np.inf),
                ubA=np.array(hi), lbx=lbx, ubx=ubx, binary=binary,
                binary_stage=np.repeat(np.arange(horizon), 2))


def ten_free_binaries(seed: int = 3) -> MIQP:
    """Ten binaries without stages (2^10 assignments), four continuous variables."""
    rng = np.random.default_rng(seed)
    n = 14
    G = rng.normal(size=(n, n))
    A = rng.normal(size=(5, n))
    return MIQP(H=G @ G.T / n, f=rng.normal(size=n) * 3, A=A, lbA=-2 * np.ones(5),
                ubA=2 * np.ones(5), lbx=np.r_[np.zeros(10), -3 * np.ones(4)],
                ubx=np.r_[np.ones(10), 3 * np.ones(4)], binary=np.arange(10))


def big_random(seed: int, nb: int = 40, nc: int = 10, m: int = 12) -> MIQP:
    """A problem far too big to finish within microseconds (2^40 assignments)."""
    rng = np.random.default_rng(seed)
    n = nb + nc
    G = rng.normal(size=(n, n))
    return MIQP(H=G @ G.T / n, f=rng.normal(size=n) * 3, A=rng.normal(size=(m, n)),
                lbA=-2 * np.ones(m), ubA=2 * np.ones(m),
                lbx=np.r_[np.zeros(nb), -3 * np.ones(nc)],
                ubx=np.r_[np.ones(nb), 3 * np.ones(nc)], binary=np.arange(nb))


def assert_solution(q: MIQP, sol, cost: float) -> None:
    assert sol.status is Status.OPTIMAL, sol.message
    assert sol.cost == pytest.approx(cost, rel=REL, abs=ABS)
    assert sol.cost == pytest.approx(q.objective(sol.x), rel=1e-12, abs=1e-12)
    assert q.violation(sol.x) <= 1e-6
    assert np.array_equal(sol.modes, q.modes(sol.x))


# --------------------------------------------------------------------------- tests
def test_reference_is_certified_on_the_bank():
    """Every reference optimum of the random bank carries a certified gap far below the
    tests' tolerance, and every infeasible one a MILP confirmation."""
    for q, cost in FEASIBLE[:12] + INFEASIBLE[:4]:
        ref = independent_reference(q)
        ev = ref.evidence
        assert ev["undecided"] == 0
        assert ev["skipped"] + ev["optimal"] + ev["infeasible"] == ev["assignments"]
        if np.isfinite(cost):
            assert ref.status == "optimal" and ref.cost == cost
            assert ref.cost - ref.lower_bound <= 1e-8 * (1 + abs(cost))
            assert ev["violation"] <= 1e-8
        else:
            assert ref.status == "infeasible" and ev["milp"].startswith("status 2")


@pytest.mark.parametrize("name", list(KNOWN))
def test_known_optima(backend, name):
    q, cost, binaries = KNOWN[name]
    assert reference(q)[0] == pytest.approx(cost, rel=1e-9, abs=1e-9)
    sol = solve(q, backend)
    assert_solution(q, sol, cost)
    assert np.array_equal(np.rint(sol.x[q.binary]), binaries)
    assert sol.backend == backend
    assert sol.solve_time_s >= 0.0


def test_random_bank_matches_brute_force(backend):
    for i, (q, cost) in enumerate(FEASIBLE):
        sol = solve(q, backend)
        assert sol.status is Status.OPTIMAL, f"problem {i}: {sol.message}"
        assert sol.cost == pytest.approx(cost, rel=REL, abs=ABS), f"problem {i}"
        assert q.violation(sol.x) <= 1e-6, f"problem {i}"
        assert sol.modes.shape == (q.binary.size // 2, 2)


def test_random_infeasible_reported(backend):
    for i, (q, _) in enumerate(INFEASIBLE):
        sol = solve(q, backend)
        assert sol.status is Status.INFEASIBLE, f"problem {i}: {sol.status} {sol.message}"
        assert not sol.ok and sol.x.size == 0 and sol.cost == np.inf


def test_logic_infeasible(backend):
    q = knapsack()
    q = MIQP(H=q.H, f=q.f, A=np.ones((1, 4)), lbA=np.array([5.0]), ubA=np.array([np.inf]),
             lbx=q.lbx, ubx=q.ubx, binary=q.binary)
    assert solve(q, backend).status is Status.INFEASIBLE


def test_empty_box_infeasible(backend):
    q = two_variable()
    q = q.with_bounds(np.array([2.0, 0.0]), np.array([1.0, 1.0]))
    sol = solve(q, backend)
    assert sol.status is Status.INFEASIBLE
    assert "empty box" in sol.message


def test_fixed_binaries_are_fine(backend):
    q, _, _ = KNOWN["two_variable_on"]
    for value, cost in ((0.0, 4.0), (1.0, 2.0)):
        fixed = q.with_bounds(np.array([-10.0, value]), np.array([10.0, value]))
        assert_solution(fixed, solve(fixed, backend), cost)


def test_pure_qp_and_no_rows(backend):
    q = MIQP(H=np.diag([2.0, 4.0]), f=np.array([-2.0, 4.0]), A=np.zeros((0, 2)),
             lbA=np.zeros(0), ubA=np.zeros(0), lbx=-np.ones(2), ubx=np.ones(2),
             binary=np.zeros(0, int))
    assert_solution(q, solve(q, backend), -3.0)   # x = (1, -1)


def test_warm_start_does_not_change_optimum(backend):
    rng = np.random.default_rng(7)
    for q, cost in FEASIBLE[:10]:
        _, x = reference(q)
        guesses = [x[q.binary], 1.0 - x[q.binary], np.ones(q.binary.size),
                   rng.integers(0, 2, q.binary.size)]
        for guess in guesses:                      # optimal, flipped, infeasible, random
            sol = solve(q, backend, warm_start=guess)
            assert sol.status is Status.OPTIMAL, sol.message
            assert sol.cost == pytest.approx(cost, rel=REL, abs=ABS)


def test_not_binary_error(backend):
    q = two_variable()
    bad = q.with_bounds(np.array([-10.0, 0.0]), np.array([10.0, 2.0]))
    with pytest.raises(NotBinaryError, match=r"\[0.0, 2.0\]"):
        solve(bad, backend)
    for lo, hi in ((np.nan, 1.0), (0.0, np.nan), (-0.5, 1.0)):     # NaN fails every test
        with pytest.raises(NotBinaryError):
            solve(q.with_bounds(np.array([-10.0, lo]), np.array([10.0, hi])), backend)
    # an empty box inside [0, 1] is infeasibility, not an error
    assert not solve(q.with_bounds(np.array([-10.0, 1.0]), np.array([10.0, 0.0])),
                     backend).ok


def test_backend_modules_check_binaries_themselves():
    from toolbox.backends import daqp as daqp_backend
    from toolbox.backends import enumeration

    bad = two_variable().with_bounds(np.array([-10.0, 0.0]), np.array([10.0, 2.0]))
    for module in (daqp_backend, enumeration):
        with pytest.raises(NotBinaryError):
            module.solve(bad)


def test_unknown_backend_names_known_ones():
    with pytest.raises(BackendError, match="known backends: daqp, bnb, cbnb, enumeration") as err:
        solve(two_variable(), "cplex")
    assert "cplex" in str(err.value)


def test_not_installed_backend_message(monkeypatch):
    monkeypatch.setitem(BACKENDS, "fake", BackendInfo(
        "toolbox.backends.fake", "no_such_package_for_tests", 'pip install "hmpc-toolbox[fake]"',
        "a backend whose package is missing"))
    with pytest.raises(BackendNotInstalledError) as err:
        solve(two_variable(), "fake")
    msg = str(err.value)
    assert "no_such_package_for_tests" in msg
    assert 'pip install "hmpc-toolbox[fake]"' in msg
    assert "Installed backends: daqp, bnb, " in msg and "enumeration" in msg  # cbnb: gcc
    assert isinstance(err.value, ImportError)
    assert "fake" not in available_backends()


def test_missing_gurobipy_names_the_extra(monkeypatch):
    info = BACKENDS["gurobi"]
    monkeypatch.setitem(BACKENDS, "gurobi", BackendInfo(
        info.module, "gurobipy_missing_for_tests", info.install, info.description))
    with pytest.raises(BackendNotInstalledError, match=r'pip install "hmpc-toolbox\[gurobi\]"'):
        solve(two_variable(), "gurobi")
    assert "gurobi" not in available_backends()


def test_available_backends_and_registry():
    names = available_backends()
    assert {"daqp", "enumeration"} <= set(names)
    assert set(names) <= set(BACKENDS)
    for info in BACKENDS.values():
        assert info.description and info.install.startswith("pip install")
    status = backends.backend_status()
    assert all(isinstance(why, str) and why for _, why in status.values())


def test_bad_arguments():
    q = two_variable()
    with pytest.raises(DimensionError, match="one value per binary"):
        solve(q, "daqp", warm_start=np.zeros(3))
    with pytest.raises(BackendError, match="time_limit"):
        solve(q, "daqp", time_limit=0.0)
    with pytest.raises(BackendError, match="eps_prox"):
        solve(q, "daqp", eps_prox=1e-6)
    with pytest.raises(BackendError, match="unknown or refused option"):
        solve(q, "daqp", not_a_setting=1)
    with pytest.raises(BackendError, match="max_assignments"):
        solve(ten_free_binaries(), "enumeration", max_assignments=100)


@pytest.mark.bonmin
def test_bonmin_refuses_other_algorithms():
    with pytest.raises(BackendError, match="B-BB"):
        solve(two_variable(), "bonmin", algorithm="B-QG")


def test_stage_mpc_243_sequences():
    """The manipulator-shaped step: daqp and enumeration agree with brute force, and
    enumeration solves far fewer than the 243 QPs thanks to its lower bounds."""
    rng = np.random.default_rng(11)
    from toolbox.backends._assignments import admissible_assignments

    for _ in range(3):
        q = stage_mpc(rng)
        lo, hi = np.zeros(10), np.ones(10)
        assert admissible_assignments(q, lo, hi, 10**6).shape == (243, 10)
        cost, _ = reference(q)
        enum = solve(q, "enumeration")
        assert_solution(q, enum, cost)
        assert enum.nodes < 243
        full = solve(q, "enumeration", prune=False)
        assert full.nodes == 243
        assert full.cost == pytest.approx(cost, rel=REL, abs=ABS)
        assert_solution(q, solve(q, "daqp"), cost)
        shifted = np.r_[np.rint(enum.x[q.binary])[2:], 0.0, 0.0]   # previous step's plan
        assert solve(q, "enumeration", warm_start=shifted).cost == pytest.approx(
            cost, rel=REL, abs=ABS)


def test_enumeration_1024_assignments():
    q = ten_free_binaries()
    cost, _ = reference(q)
    sol = solve(q, "enumeration")
    assert_solution(q, sol, cost)
    assert 1 <= sol.nodes <= 1024
    assert_solution(q, solve(q, "daqp"), cost)


def test_daqp_singular_continuous_hessian_is_exact():
    """z-like columns with no curvature (only through big-M rows) stay exact."""
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = random_miqp(rng)
        H = q.H.copy()
        j = q.continuous[0]
        H[j, :] = 0.0
        H[:, j] = 0.0
        q = MIQP(H=H, f=q.f, c=q.c, A=q.A, lbA=q.lbA, ubA=q.ubA, lbx=q.lbx, ubx=q.ubx,
                 binary=q.binary, binary_stage=q.binary_stage)
        cost, _ = reference(q)
        sol = solve(q, "daqp")
        if np.isfinite(cost):
            assert_solution(q, sol, cost)
        else:
            assert sol.status is Status.INFEASIBLE


@pytest.mark.parametrize("limit", [1e-9, 1e-4])
def test_daqp_time_limit_never_a_wrong_optimal(limit):
    for seed in range(3):
        q = big_random(seed, nb=26)
        best = solve(q, "daqp")
        assert best.status is Status.OPTIMAL
        _check_limited(q, solve(q, "daqp", time_limit=limit), best.cost)


def test_daqp_time_limit_on_a_huge_problem():
    sol = solve(big_random(0, nb=40), "daqp", time_limit=1e-9)
    assert sol.status is Status.TIME_LIMIT_NO_INCUMBENT


def test_time_limit_keeps_the_warm_start_incumbent():
    q = ten_free_binaries()
    cost, x = reference(q)
    for name in ("daqp", "enumeration"):
        sol = solve(q, name, time_limit=1e-9, warm_start=x[q.binary])
        assert sol.status is Status.TIME_LIMIT_FEASIBLE, (name, sol.message)
        assert sol.cost == pytest.approx(cost, rel=REL, abs=ABS)
        assert q.violation(sol.x) <= 1e-6


def test_enumeration_time_limit():
    q = ten_free_binaries()
    sol = solve(q, "enumeration", time_limit=1e-9, prune=False)
    assert sol.status is Status.TIME_LIMIT_NO_INCUMBENT
    assert sol.nodes == 0


def test_enumeration_mixed_stage_and_unstaged_binaries():
    """Binaries of stage -1 are groups of their own; logic rows across groups still
    filter the product."""
    for q, cost in FEASIBLE[:10]:
        stage = q.binary_stage.copy()
        stage[2:4] = -1                      # stage 1's binaries lose their stage
        mixed = MIQP(H=q.H, f=q.f, c=q.c, A=q.A, lbA=q.lbA, ubA=q.ubA, lbx=q.lbx,
                     ubx=q.ubx, binary=q.binary, binary_stage=stage)
        assert_solution(mixed, solve(mixed, "enumeration"), cost)


def test_daqp_iteration_limit_is_a_limit_status():
    q = ten_free_binaries()
    cost, _ = reference(q)
    for it in (1, 5, 20, 1000):
        sol = solve(q, "daqp", iter_limit=it)
        assert sol.status in (*LIMITS, Status.OPTIMAL), sol.message
        if sol.status is Status.OPTIMAL:
            assert sol.cost == pytest.approx(cost, rel=REL, abs=ABS)
        if sol.status is Status.TIME_LIMIT_NO_INCUMBENT:
            assert "iter_limit" in sol.message


def test_backends_print_nothing(backend, capfd):
    q, cost, _ = KNOWN["knapsack"]
    assert_solution(q, solve(q, backend), cost)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def _check_limited(q: MIQP, sol, best: float) -> None:
    """A limited solve is a limit status with a feasible incumbent no better than the
    optimum, or a correct OPTIMAL — never a wrong OPTIMAL."""
    assert sol.status in (*LIMITS, Status.OPTIMAL), sol.message
    if sol.status is Status.OPTIMAL:
        assert sol.cost == pytest.approx(best, rel=REL, abs=ABS)
    elif sol.status is Status.TIME_LIMIT_FEASIBLE:
        assert q.violation(sol.x) <= 1e-6
        assert sol.cost >= best - 1e-6 * abs(best)
    else:
        assert sol.x.size == 0


@pytest.mark.gurobi
def test_gurobi_time_limit():
    for seed in range(2):
        q = big_random(seed)
        best = solve(q, "daqp")
        assert best.status is Status.OPTIMAL
        _check_limited(q, solve(q, "gurobi", time_limit=1e-3), best.cost)


@pytest.mark.bonmin
def test_bonmin_time_limit():
    q = big_random(0)
    best = solve(q, "daqp")
    _check_limited(q, solve(q, "bonmin", time_limit=0.02), best.cost)


@pytest.mark.gurobi
def test_gurobi_size_limited_licence_is_a_clear_error():
    n = 2100                                   # above the pip licence's 2000 variables
    q = MIQP(H=np.eye(n), f=-np.ones(n), A=np.zeros((0, n)), lbA=np.zeros(0),
             ubA=np.zeros(0), lbx=np.zeros(n), ubx=np.ones(n), binary=np.arange(5))
    try:
        sol = solve(q, "gurobi")
    except BackendError as err:                # the size-limited licence
        assert "licence refuses" in str(err) and "'daqp'" in str(err)
    else:                                      # a full licence
        assert sol.status is Status.OPTIMAL


def test_exactly_one_mode_per_stage(backend):
    """Logic rows that are equalities on binaries (exactly one mode per stage)."""
    checked = 0
    for q, _ in FEASIBLE[:12]:
        stages = q.binary.size // 2
        lbA = q.lbA.copy()
        lbA[:stages] = 1.0                       # d1 + d2 == 1
        one = MIQP(H=q.H, f=q.f, c=q.c, A=q.A, lbA=lbA, ubA=q.ubA, lbx=q.lbx, ubx=q.ubx,
                   binary=q.binary, binary_stage=q.binary_stage)
        cost, _ = reference(one)
        sol = solve(one, backend)
        if np.isfinite(cost):
            assert_solution(one, sol, cost)
            assert np.all(sol.modes.sum(axis=1) == 1)
            checked += 1
        else:
            assert sol.status is Status.INFEASIBLE
    assert checked >= 4


# --------------------------------------------------------------------------- per-call caches
def _copy(q: MIQP) -> MIQP:
    """The same MIQP with fresh arrays (so that in-place edits of one leave the other)."""
    return MIQP(H=q.H.copy(), f=q.f.copy(), c=q.c, A=q.A.copy(), lbA=q.lbA.copy(),
                ubA=q.ubA.copy(), lbx=q.lbx.copy(), ubx=q.ubx.copy(), binary=q.binary.copy(),
                binary_stage=q.binary_stage.copy(), binary_names=q.binary_names)


@pytest.mark.parametrize("backend", ["daqp", "enumeration"])
def test_caches_follow_in_place_changes(backend):
    """The per-structure caches are keyed by the data, not by the arrays' identity: an
    MIQP edited in place between two solves is solved afresh."""
    rng = np.random.default_rng(21)
    q = _copy(stage_mpc(rng))
    other = stage_mpc(rng)
    cost, _ = reference(q)
    assert_solution(q, solve(q, backend), cost)
    for name in ("H", "f", "A", "lbA", "ubA", "lbx", "ubx"):
        getattr(q, name)[...] = getattr(other, name)
        cost, _ = reference(q)
        assert_solution(q, solve(q, backend), cost)
    q.lbx[q.binary[:2]] = 1.0                        # stage 0: both modes on, infeasible
    assert solve(q, backend).status is Status.INFEASIBLE
    q.ubx[q.binary[0]] = 2.0                         # not a binary any more
    with pytest.raises(NotBinaryError):
        solve(q, backend)
    with pytest.raises(NotBinaryError):              # nothing of it was cached
        solve(q, backend)


def test_daqp_sequence_of_steps_matches_fresh_solves():
    """A controller-like sequence (same structure, changing data, repeated problems)
    gives exactly what solving each problem on its own with fresh arrays gives."""
    rng = np.random.default_rng(5)
    steps = [stage_mpc(rng) for _ in range(4)]
    sequence = [steps[i] for i in (0, 1, 1, 2, 0, 3, 3, 1)]
    for q in sequence:
        sol = solve(q, "daqp")
        fresh = solve(_copy(q), "daqp")
        assert sol.status is fresh.status
        assert sol.cost == fresh.cost and sol.message == fresh.message
        assert np.array_equal(sol.x, fresh.x) and np.array_equal(sol.modes, fresh.modes)
    assert {solve(q, "daqp").status for q in sequence} == {Status.OPTIMAL,
                                                           Status.INFEASIBLE}


def test_enumeration_reuses_its_assignments_but_not_across_logic_changes():
    from toolbox.backends._assignments import admissible_assignments

    q = _copy(stage_mpc(np.random.default_rng(2)))
    lo, hi = np.zeros(10), np.ones(10)
    B = admissible_assignments(q, lo, hi, 10**6)
    assert B.shape == (243, 10) and not B.flags.writeable
    assert admissible_assignments(_copy(q), lo, hi, 10**6) is B
    q.ubA[0] = 2.0                                   # stage 0 may now use both modes
    assert admissible_assignments(q, lo, hi, 10**6).shape == (324, 10)
    with pytest.raises(BackendError, match="max_assignments"):
        admissible_assignments(q, lo, hi, 300)


@pytest.mark.parametrize("stage", [[0, 0, 1, 1, 2, 2], [1, 0, 1, 0, 2, 2], [0, 0, 0, 1, 2, 2],
                                   [0, -1, 0, 1, 1, -1], [-1] * 6, [2, 2, 1, 1, 0, 0]])
def test_the_backends_modes_are_miqp_modes(stage):
    """``common.modes`` (the backends' fast path, a reshape where the stages come in
    order with equal counts) against :meth:`MIQP.modes` for ordered, interleaved, uneven,
    partly stageless, stageless and reversed layouts.  Sabotage: every layout taken as
    the plain reshape (four of the six fail, seen)."""
    from toolbox.backends.common import modes

    n = 9
    q = MIQP(H=np.eye(n), f=np.zeros(n), A=np.zeros((0, n)), lbA=np.zeros(0),
             ubA=np.zeros(0), lbx=np.zeros(n), ubx=np.ones(n), binary=np.arange(3, 9),
             binary_stage=np.array(stage))
    x = np.array([0.3, 0.1, 0.7, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    got, want = modes(q, x), q.modes(x)
    assert got.shape == want.shape and got.dtype == want.dtype
    np.testing.assert_array_equal(got, want)
