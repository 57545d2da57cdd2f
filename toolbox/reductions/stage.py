"""The lowered stage model: after logic and big-M, everything is affine / quadratic.

:class:`Lower` is the chain's link from the reduced declaration (:class:`HybridOCP`) to
the :class:`StageModel`, one stage as CasADi functions; the unrolling repeats it over the
horizon.  Its variables are the reduced declaration's, so it inverts as the identity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ModelError, NonlinearError
from ..hybrid.affine import linear_parts
from ..hybrid.variables import BINARY_KINDS, Var
from .chain import HybridOCP, Reduction


@dataclass
class StageModel:
    """One stage of the reduced problem as CasADi functions (no horizon: the unrolling's).

    ``F(x, v, p) -> (x_next, g, lbg, ubg, stage_cost)`` and
    ``T(x, t, p) -> (g_N, lbg_N, ubg_N, terminal_cost)``, with x the stacked states, v the
    stacked stage decisions (inputs, binaries, auxiliary binaries, auxiliaries), t the
    terminal decisions (auxiliaries of terminal norm terms; usually none) and p the
    stacked parameters (each flattened column-major).
    """

    x_vars: list[Var]
    v_vars: list[Var]
    p_vars: list[Var]
    F: ca.Function
    T: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbv: np.ndarray
    ubv: np.ndarray
    v_binary: np.ndarray
    switching: list[tuple[int, float, bool]]
    row_names: list[str]
    t_vars: list[Var] = field(default_factory=list)
    lbt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ubt: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def nx(self) -> int:
        return self.lbx.size

    @property
    def nv(self) -> int:
        return self.lbv.size

    @property
    def nt(self) -> int:
        """Number of terminal decisions."""
        return self.lbt.size

    def t_labels(self, k: int) -> list[str]:
        """Labels of the terminal decisions at the terminal stage ``k`` (the horizon N)."""
        return [f"{v.label(i)}@{k}" for v in self.t_vars for i in range(v.size)]

    def t_slices(self) -> dict[str, slice]:
        """Position of each terminal decision within t."""
        return _slices(self.t_vars)

    @property
    def np_(self) -> int:
        return int(sum(v.size for v in self.p_vars))

    def v_labels(self, k: int) -> list[str]:
        """Labels of stage k's decisions."""
        return [f"{v.label(i)}@{k}" for v in self.v_vars for i in range(v.size)]

    def x_labels(self, k: int) -> list[str]:
        """Labels of stage k's states."""
        return [f"{v.label(i)}@{k}" for v in self.x_vars for i in range(v.size)]

    def v_slices(self) -> dict[str, slice]:
        """Position of each decision variable within a stage's v."""
        return _slices(self.v_vars)

    def x_slices(self) -> dict[str, slice]:
        """Position of each state within x."""
        return _slices(self.x_vars)


def _slices(vars_: list[Var]) -> dict[str, slice]:
    out, i = {}, 0
    for v in vars_:
        out[v.name] = slice(i, i + v.size)
        i += v.size
    return out


def _stack(vars_: list[Var]) -> ca.SX:
    return ca.vertcat(*[ca.vec(v.sym) for v in vars_]) if vars_ else ca.SX(0, 1)


def _check_declared(sysm, declared: ca.SX, parts) -> None:
    """Refuse expressions with symbols that are not variables of ``sysm`` (a cost or a
    constraint built on the symbols of another system, or on a bare ``ca.SX.sym``)."""
    known = {declared[i].element_hash() for i in range(declared.numel())}
    for what, expr in parts:
        foreign = [str(s) for s in ca.symvar(expr) if s.element_hash() not in known]
        if foreign:
            raise ModelError(
                f"{what} uses {', '.join(sorted(set(foreign)))}, which "
                f"{'is' if len(set(foreign)) == 1 else 'are'} not a variable of the system "
                f"'{sysm.name}': build the cost and the constraints from the variables that "
                "this system's state(), input(), binary(), parameter() ... returned (a "
                "second system with the same names has different symbols)")


def lower(ocp: HybridOCP) -> StageModel:
    """Build the stage functions of a fully reduced problem (no products/indicators/logic)."""
    sysm = ocp.system
    sysm.check()
    if sysm.products or sysm.indicators or sysm.logic:
        raise ModelError("lower() needs the logic and big-M reductions applied first")
    if ocp.cost.norms:
        raise ModelError("lower() needs the norm-epigraph reduction applied first "
                         "(toolbox.reductions.NormEpigraph)")
    xs, vs, ps, ts = sysm.states, sysm.decisions, sysm.parameters, sysm.terminal_decisions
    X, V, P, Tv = _stack(xs), _stack(vs), _stack(ps), _stack(ts)
    XV = ca.vertcat(X, V)
    XT = ca.vertcat(X, Tv)
    ocp.cost.check(ca.vertcat(XV, Tv))
    x_next = ca.vertcat(*[sysm.dynamics[v.name] for v in xs])
    stage = [c for c in sysm.constraints if not c.terminal]
    term = [c for c in sysm.constraints if c.terminal]
    g = ca.vertcat(*[c.expr for c in stage]) if stage else ca.SX(0, 1)
    lbg = ca.vertcat(*[c.lb for c in stage]) if stage else ca.SX(0, 1)
    ubg = ca.vertcat(*[c.ub for c in stage]) if stage else ca.SX(0, 1)
    names = [f"{c.name}[{i}]" for c in stage for i in range(c.expr.numel())]
    linear_parts(x_next, XV, "the dynamics")
    linear_parts(g, XV, "a constraint")
    for what, b in (("constraint bounds", lbg), ("constraint bounds", ubg)):
        if ca.depends_on(b, XV):
            raise ModelError(f"{what} may depend on parameters only, not on states or "
                             "decisions; move the variable into the expression")
    gN = ca.vertcat(*[c.expr for c in term]) if term else ca.SX(0, 1)
    lbgN = ca.vertcat(*[c.lb for c in term]) if term else ca.SX(0, 1)
    ubgN = ca.vertcat(*[c.ub for c in term]) if term else ca.SX(0, 1)
    if ca.depends_on(gN, V):
        raise ModelError("terminal constraints may involve states, parameters and terminal "
                         "auxiliaries (auxiliary(..., terminal=True)) only")
    if ca.depends_on(g, Tv):
        raise ModelError("stage constraints may not involve terminal decisions")
    linear_parts(gN, XT, "a terminal constraint")
    lk = ocp.cost.stage_expr()
    lN = ocp.cost.terminal_expr()
    _check_declared(sysm, ca.vertcat(X, V, P, Tv),
                    (("the dynamics", x_next), ("a stage constraint", ca.vertcat(g, lbg, ubg)),
                     ("a terminal constraint", ca.vertcat(gN, lbgN, ubgN)),
                     ("the stage cost", lk), ("the terminal cost", lN)))
    if ca.depends_on(lN, V):
        raise ModelError("the terminal cost may involve states and parameters only")
    if ca.depends_on(lk, Tv):
        raise ModelError("the stage cost may not involve terminal decisions")
    for what, l_, w in (("stage cost", lk, XV), ("terminal cost", lN, XT)):
        Hs = ca.hessian(l_, w)[0]
        if ca.depends_on(Hs, w):
            raise NonlinearError(f"the {what} must be quadratic in states and decisions")
    F = ca.Function("stage", [X, V, P], [x_next, g, lbg, ubg, lk],
                    ["x", "v", "p"], ["x_next", "g", "lbg", "ubg", "l"])
    T = ca.Function("terminal", [X, Tv, P], [gN, lbgN, ubgN, lN],
                    ["x", "t", "p"], ["g", "lbg", "ubg", "l"])
    v_binary = np.concatenate([np.full(v.size, v.kind in BINARY_KINDS) for v in vs]) \
        if vs else np.zeros(0, bool)
    switching = []
    for s in ocp.cost.switching:
        idx = [i for i in range(V.numel()) if ca.is_equal(V[i], s.binary)]
        if not idx or not v_binary[idx[0]]:
            raise ModelError(f"switching penalty on '{s.binary}', which is not a binary "
                             "decision of the system")
        switching.append((idx[0], s.weight, s.include_previous))
    def cat(vals):
        return (np.concatenate(vals) if vals else np.zeros(0))
    return StageModel(xs, vs, ps, F, T, cat([v.lb for v in xs]), cat([v.ub for v in xs]),
                      cat([v.lb for v in vs]), cat([v.ub for v in vs]), v_binary, switching,
                      names, ts, cat([v.lb for v in ts]),
                      cat([v.ub for v in ts]))


class Lower(Reduction):
    """The fully reduced declaration as one stage of CasADi functions (:func:`lower`)."""

    name = "lowering to the stage model"

    def accepts(self, problem) -> bool:
        return isinstance(problem, HybridOCP)

    def apply(self, problem: HybridOCP):
        return lower(problem), None
