"""Each link of the reduction chain on its own: logic rows, big-M, elimination, presolve."""

import itertools

import casadi as ca
import numpy as np
import pytest

from tests.reference import brute_force
from toolbox.hybrid import (
    And,
    AtLeastOne,
    AtMostOne,
    Cost,
    ExactlyOne,
    HybridSystem,
    Iff,
    Implies,
    Not,
    Or,
)
from toolbox.hybrid.logic import to_rows
from toolbox.miqp import MIQP
from toolbox.mpc import HybridMPC
from toolbox.reductions import drop_implied_rows, singleton_rows_to_bounds

a, b, c = (ca.SX.sym(n) for n in "abc")
FORMULAS = {
    "implies": (Implies(a, b), lambda x, y, z: (not x) or y),
    "iff": (Iff(a, Or(b, c)), lambda x, y, z: x == (y or z)),
    "and_or": (Or(And(a, b), Not(c)), lambda x, y, z: (x and y) or not z),
    "at_most_one": (AtMostOne(a, b, c), lambda x, y, z: x + y + z <= 1),
    "exactly_one": (ExactlyOne(a, b, c), lambda x, y, z: x + y + z == 1),
    "at_least_one": (AtLeastOne(a, b), lambda x, y, z: x + y >= 1),
    "nested": (Implies(And(a, Not(b)), Iff(c, a)), lambda x, y, z: not (x and not y) or z == x),
}


@pytest.mark.parametrize("name", sorted(FORMULAS))
def test_logic_rows_have_the_formula_truth_table(name):
    formula, truth = FORMULAS[name]
    rows = to_rows(formula)
    f = ca.Function("rows", [ca.vertcat(a, b, c)], [ca.vertcat(*[r.expr() for r in rows])])
    lb = np.array([r.lb for r in rows])
    ub = np.array([r.ub for r in rows])
    for bits in itertools.product((0, 1), repeat=3):
        v = np.array(f(bits)).reshape(-1)
        holds = bool(np.all((v >= lb - 1e-12) & (v <= ub + 1e-12)))
        assert holds == bool(truth(*bits)), (name, bits)


def _hard_mode_system(with_extra_use: bool = False, cost_offset: float = 0.0):
    """The paper's structure in one joint: q, qdot, z = d * Ts * f, f in [-a, a]."""
    Ts, amax = 0.05, 4.0
    s = HybridSystem("hard")
    q = s.state("q", 1, lb=-3, ub=3)
    v = s.state("v", 1, lb=-2, ub=2)
    f = s.input("f", 1, lb=-amax, ub=amax)
    d = s.binary("d")
    unom = s.parameter("unom", 1)
    z = s.product(d, Ts * f, name="z")
    extra = 0.01 * f if with_extra_use else 0
    vn = v + Ts * unom - d * Ts * unom + z + extra
    s.set_dynamics(v, vn)
    s.set_dynamics(q, q + 0.5 * Ts * (v + vn))
    s.constraint(v, -1.0, 1.0)
    cost = Cost().track(q, 2.0, ref=1.0, terminal_weight=2.0).track(f, 0.01, ref=cost_offset)
    cost.linear(d, 1.5)
    return s, cost


def test_factor_elimination_drops_f_and_half_the_big_m_rows():
    s, cost = _hard_mode_system()
    full = HybridMPC(s, cost, 4, eliminate=False, presolve=False)
    red = HybridMPC(s, cost, 4, eliminate=True, presolve=False)
    assert "f" not in red.reduced.system.variables
    assert "f" in full.reduced.system.variables
    rows = lambda m: sum(1 for n in m.stage.row_names if n.startswith("bigM"))  # noqa: E731
    assert rows(red) * 2 == rows(full)
    x0, prm = np.array([0.0, 0.9]), {"unom": 3.0}
    sf, sr = full.solve(x0, prm, backend="enumeration"), red.solve(x0, prm, backend="enumeration")
    assert sr.cost == pytest.approx(sf.cost, rel=1e-7)
    # f comes back through the inverse of the elimination: z = d Ts f
    np.testing.assert_allclose(sr.variables["z"], sr.variables["d"] * 0.05 * sr.variables["f"],
                               atol=1e-9)
    assert red.big_m[0].kind == "product (factor eliminated)"
    assert red.big_m[0].M == pytest.approx(0.05 * 4.0)


@pytest.mark.parametrize("kw", [{"with_extra_use": True}, {"cost_offset": 1.0}])
def test_factor_elimination_refuses_when_not_exact(kw):
    s, cost = _hard_mode_system(**kw)
    red = HybridMPC(s, cost, 3, eliminate=True)
    assert "f" in red.reduced.system.variables


def _random_miqp(seed: int) -> MIQP:
    rng = np.random.default_rng(seed)
    n, m = 6, 5
    L = rng.standard_normal((n, n))
    A = rng.standard_normal((m, n))
    A[0] = 0
    A[0, 2] = 2.0                      # a singleton row
    A = np.vstack([A, np.ones((1, n))])  # sum(x) <= 100: implied by the bounds
    lbA = np.concatenate([-np.abs(rng.standard_normal(m)) - 0.5, [-np.inf]])
    ubA = np.concatenate([np.abs(rng.standard_normal(m)) + 0.5, [100.0]])
    lbx, ubx = np.full(n, -2.0), np.full(n, 2.0)
    lbx[:2], ubx[:2] = 0.0, 1.0
    return MIQP(H=L @ L.T + 0.1 * np.eye(n), f=rng.standard_normal(n), A=A, lbA=lbA, ubA=ubA,
                lbx=lbx, ubx=ubx, binary=np.array([0, 1]))


@pytest.mark.parametrize("seed", range(10))
def test_presolve_links_keep_the_optimum_and_shrink(seed):
    q = _random_miqp(seed)
    s1 = singleton_rows_to_bounds(q)
    s2 = drop_implied_rows(s1)
    assert s1.m == q.m - 1 and s2.m == s1.m - 1
    ref = brute_force(q)[0]
    for reduced in (s1, s2):
        got = brute_force(reduced)[0]
        assert (got == pytest.approx(ref, rel=1e-9)) if np.isfinite(ref) else not np.isfinite(got)
