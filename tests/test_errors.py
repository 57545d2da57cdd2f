"""Bad input gets a clear exception of its own class."""

import numpy as np
import pytest

from problems import bemporad_morari
from toolbox import (
    BackendError,
    BigMError,
    DimensionError,
    ModelError,
    NonlinearError,
    NotBinaryError,
)
from toolbox.backends import solve
from toolbox.hybrid import Cost, HybridSystem
from toolbox.miqp import MIQP
from toolbox.mpc import HybridMPC


def _simple(bounded: bool = True):
    s = HybridSystem("s")
    x = s.state("x", 1, lb=-1, ub=1)
    u = s.input("u", 1, lb=-1 if bounded else None, ub=1 if bounded else None)
    d = s.binary("d")
    z = s.product(d, 2 * u + x, name="z")
    s.set_dynamics(x, 0.5 * x + z)
    return s, Cost().track(x, 1.0).track(u, 1.0)


def test_unbounded_product_names_the_variable():
    s, cost = _simple(bounded=False)
    with pytest.raises(BigMError, match=r"'u'.*no finite lower bound.*lb="):
        HybridMPC(s, cost, 3)


def test_unbounded_factor_that_lives_only_in_its_product_names_the_variable():
    """The product-factor elimination must not take an unbounded factor: d = 0 would no
    longer force z = 0 (it once returned 'optimal' with z != 0 while d = 0)."""
    s = HybridSystem("s")
    x = s.state("x", 1, lb=-10, ub=10)
    u = s.input("u", 1)                       # no bounds, enters only through z
    d = s.binary("d")
    s.set_dynamics(x, x + s.product(d, u, name="z"))
    with pytest.raises(BigMError, match=r"'u'.*no finite lower bound"):
        HybridMPC(s, Cost().track(x, 1.0).linear(d, 100.0), 3)


def test_wrong_dimensions():
    s = HybridSystem("s")
    x = s.state("x", 2, lb=-1, ub=1)
    with pytest.raises(DimensionError, match="must have 2 rows"):
        s.set_dynamics(x, x[0])
    with pytest.raises(DimensionError, match="bound of 'y'"):
        s.state("y", 3, lb=[0, 1])
    p = bemporad_morari.build()
    mpc = HybridMPC(p.system, p.cost, 3)
    with pytest.raises(DimensionError, match="x0 must have 2 entries"):
        mpc.solve([1.0, 0.0, 0.0])


def test_nonlinear_dynamics_are_refused():
    s = HybridSystem("s")
    x = s.state("x", 1, lb=-1, ub=1)
    u = s.input("u", 1, lb=-1, ub=1)
    s.set_dynamics(x, x * u)
    with pytest.raises(NonlinearError, match="sys.product"):
        HybridMPC(s, Cost().track(x, 1.0), 2)


def test_product_with_a_non_binary():
    s = HybridSystem("s")
    x = s.state("x", 1, lb=-1, ub=1)
    u = s.input("u", 1, lb=-1, ub=1)
    with pytest.raises(ModelError, match="not a binary"):
        s.product(u, x)


def test_unknown_backend():
    p = bemporad_morari.build()
    mpc = HybridMPC(p.system, p.cost, 3)
    with pytest.raises(BackendError, match="daqp"):
        mpc.solve(p.x0, backend="cplex_please")


def test_non_binary_variable_given_to_daqp_branching():
    q = MIQP(H=np.eye(2), f=np.array([1.0, -1.0]), A=np.zeros((0, 2)), lbA=[], ubA=[],
             lbx=[0.0, -1.0], ubx=[2.0, 1.0], binary=[0])
    with pytest.raises(NotBinaryError, match=r"bounds \[0.0, 2.0\]"):
        solve(q, "daqp")


def test_missing_and_unknown_parameters():
    s = HybridSystem("s")
    x = s.state("x", 1, lb=-1, ub=1)
    r = s.parameter("r", 1)
    u = s.input("u", 1, lb=-1, ub=1)
    s.set_dynamics(x, x + u)
    mpc = HybridMPC(s, Cost().track(x, 1.0, ref=r), 3)
    with pytest.raises(ModelError, match="parameter 'r' has no value"):
        mpc.solve([0.0])
    with pytest.raises(ModelError, match="unknown parameter"):
        mpc.solve([0.0], {"r": 0.0, "q": 1.0})
    with pytest.raises(DimensionError, match="parameter 'r'"):
        mpc.solve([0.0], {"r": np.zeros((7, 2))})
    assert mpc.solve([0.0], {"r": np.linspace(0, 1, 4)}).ok


def test_initial_state_outside_bounds_is_an_infeasible_status():
    p = bemporad_morari.build()
    sol = HybridMPC(p.system, p.cost, 3).solve([11.0, 0.0])
    assert sol.status.value == "infeasible"
    assert "x[0]" in sol.message


def test_bad_weights():
    s, _ = _simple()
    x = s.variables["x"].sym
    with pytest.raises(ModelError, match="positive semidefinite"):
        Cost().track(x, -1.0)
    with pytest.raises(DimensionError):
        Cost().track(x, np.eye(3))


def _integrator(name: str):
    sysm = HybridSystem(name)
    x = sysm.state("x", 1, lb=-5.0, ub=5.0)
    u = sysm.input("u", 1, lb=-1.0, ub=1.0)
    sysm.set_dynamics(x, x + u)
    return sysm, x, u


def test_a_cost_on_another_systems_symbols_names_them():
    """Two systems with the same names have different symbols: a cost built on the
    second and given with the first is refused by name, not by CasADi's 'free variables'."""
    first, _, _ = _integrator("first")
    _, x2, u2 = _integrator("second")
    with pytest.raises(ModelError, match=r"stage cost uses u, x.*not a variable of the "
                                         r"system 'first'"):
        HybridMPC(first, Cost().track(x2, 1.0).track(u2, 0.1), horizon=3)


def test_a_constraint_on_another_systems_symbol_names_it():
    first, x1, _ = _integrator("first")
    _, _, u2 = _integrator("second")
    first.constraint(x1 + u2, ub=1.0)
    with pytest.raises(ModelError, match=r"stage constraint uses u, which is not"):
        HybridMPC(first, Cost().track(x1, 1.0), horizon=3)


def test_an_initial_state_outside_its_bounds_is_infeasible_and_named():
    """x0 beyond a declared state bound (the big-M rows hold only inside them) is status
    INFEASIBLE naming the state, not an answer; on the bound (within 1e-9) it is solved.
    Sabotage: the check skipped, fails (an optimal answer is returned, seen)."""
    from toolbox.solution import Status

    s, cost = _simple()
    mpc = HybridMPC(s, cost, 3)
    for x0 in (1.0 + 1e-6, -1.0 - 1e-6):
        sol = mpc.solve([x0])
        assert sol.status is Status.INFEASIBLE
        assert "x0 violates the declared bounds of x" in sol.message
    assert mpc.solve([1.0 + 1e-10]).status is Status.OPTIMAL
