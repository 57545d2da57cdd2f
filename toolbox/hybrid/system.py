"""Declaring a discrete-time hybrid system in CasADi.

A :class:`HybridSystem` holds states, continuous and binary inputs, auxiliary variables,
known parameters, affine dynamics, products of binaries with affine expressions,
indicator links, logic and linear constraints.  It is a declaration only: the reduction
chain (:mod:`toolbox.reductions`) turns it into linear rows (logic, big-M) and an MIQP.

Example
-------
>>> import numpy as np
>>> from toolbox.hybrid import HybridSystem
>>> sys = HybridSystem("switched integrator")
>>> x = sys.state("x", 1, lb=-5, ub=5)
>>> u = sys.input("u", 1, lb=-1, ub=1)
>>> d = sys.binary("d")
>>> z = sys.product(d, 2 * u)          # z = d * 2u, big-M rows derived from |u| <= 1
>>> sys.set_dynamics(x, x + u + z)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import DimensionError, ModelError
from .affine import as_column
from .logic import Formula, Lit, Not, as_formula
from .variables import BINARY_KINDS, DECISION_KINDS, Kind, Var, as_bounds, check_bounds


@dataclass(frozen=True)
class BinaryLiteral:
    """A binary symbol, possibly negated (``Not(d)`` stands for ``1 - d``)."""

    sym: ca.SX
    positive: bool = True

    def value(self) -> ca.SX:
        """``d`` or ``1 - d``."""
        return self.sym if self.positive else 1 - self.sym

    def __str__(self) -> str:
        return str(self.sym) if self.positive else f"(1 - {self.sym})"


@dataclass(frozen=True)
class Product:
    """``z = d * expr`` with ``d`` binary and ``expr`` affine (one z per row of expr)."""

    z: Var
    d: BinaryLiteral
    expr: ca.SX | None
    eliminated_m: np.ndarray | None = None   # set when the factor was eliminated
    eliminated_M: np.ndarray | None = None


@dataclass(frozen=True)
class Indicator:
    """Link between a binary and ``g <= 0`` (every row), with margin eps for ``g > 0``.

    ``mode`` is ``"iff"`` ([d = 1] <-> [g <= 0], g scalar) or ``"implies"`` ([d = 1] ->
    [g <= 0], any number of rows).
    """

    d: BinaryLiteral
    g: ca.SX
    eps: float
    mode: str
    name: str


@dataclass(frozen=True)
class Constraint:
    """``lb <= expr <= ub`` with expr affine in the decision variables and states.

    ``lb`` and ``ub`` may depend on parameters.
    """

    expr: ca.SX
    lb: ca.SX
    ub: ca.SX
    name: str
    terminal: bool = False


@dataclass(frozen=True)
class LogicStatement:
    """A propositional formula over binaries that must hold at every stage."""

    formula: Formula
    name: str


@dataclass
class HybridSystem:
    """A discrete-time hybrid system in MLD-compatible form.

    All declaration methods return CasADi SX symbols (columns) to build expressions with.
    Every expression must be affine in states and decision variables; coefficients may
    depend on parameters (e.g. ``d * p`` with ``p`` a known parameter is fine).
    """

    name: str = "hybrid"
    variables: dict[str, Var] = field(default_factory=dict)
    dynamics: dict[str, ca.SX] = field(default_factory=dict)
    products: list[Product] = field(default_factory=list)
    indicators: list[Indicator] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    logic: list[LogicStatement] = field(default_factory=list)
    evaluation: list[tuple] = field(default_factory=list)  # rules to evaluate aux exactly

    # ---- declaring variables ------------------------------------------------------------
    def _add(self, name: str, size: int | tuple[int, int], lb, ub, kind: Kind,
             origin: str = "declared", unit: str = "") -> ca.SX:
        if not isinstance(name, str) or not name.isidentifier():
            raise ModelError(f"variable name {name!r} must be a Python identifier")
        if name in self.variables:
            raise ModelError(f"variable '{name}' is declared twice in system '{self.name}'")
        rows, cols = (size, 1) if np.isscalar(size) else tuple(size)
        if int(rows) < 1 or int(cols) < 1:
            raise DimensionError(f"variable '{name}' must have a positive size, got {size}")
        sym = ca.SX.sym(name, int(rows), int(cols))
        n = sym.numel()
        lo, hi = as_bounds(name, lb, n, -np.inf), as_bounds(name, ub, n, np.inf)
        check_bounds(name, lo, hi)
        if not isinstance(unit, str):
            raise ModelError(f"the unit of '{name}' must be a string such as 'degC', got "
                             f"{unit!r}")
        self.variables[name] = Var(name, sym, lo, hi, kind, origin, unit)
        return sym

    def state(self, name: str, size: int = 1, lb=None, ub=None, *, unit: str = "") -> ca.SX:
        """Declare a continuous state with bounds (in the units of the user's model;
        ``unit`` names them for labels and figures, e.g. ``"degC"``)."""
        return self._add(name, size, lb, ub, Kind.STATE, unit=unit)

    def input(self, name: str, size: int = 1, lb=None, ub=None, *, unit: str = "") -> ca.SX:
        """Declare a continuous decision input with bounds (``unit``: as in
        :meth:`state`)."""
        return self._add(name, size, lb, ub, Kind.INPUT, unit=unit)

    def binary(self, name: str, size: int = 1) -> ca.SX:
        """Declare a binary decision input (a mode switch), values in {0, 1}."""
        return self._add(name, size, 0.0, 1.0, Kind.BINARY)

    def auxiliary(self, name: str, size: int = 1, lb=None, ub=None, *,
                  terminal: bool = False) -> ca.SX:
        """Declare a continuous auxiliary decision variable with bounds.

        With ``terminal`` it exists at the terminal stage N only, for terminal constraints
        and terminal cost terms (e.g. an epigraph of a terminal speed); a stage constraint
        or stage cost that uses it is refused when the problem is built.
        """
        return self._add(name, size, lb, ub, Kind.TERMINAL_AUX if terminal else Kind.AUX)

    def parameter(self, name: str, shape: int | tuple[int, int] = 1, lb=None,
                  ub=None, *, unit: str = "") -> ca.SX:
        """Declare known data given at every stage (references, disturbances, sequences).

        Bounds are needed only where a parameter enters a product or an indicator
        (``unit``: as in :meth:`state`).
        """
        return self._add(name, shape, lb, ub, Kind.PARAMETER, unit=unit)

    # ---- hybrid constructs --------------------------------------------------------------
    def _literal(self, d) -> BinaryLiteral:
        f = as_formula(d) if not isinstance(d, BinaryLiteral) else d
        if isinstance(f, BinaryLiteral):
            lit = f
        elif isinstance(f, Lit):
            lit = BinaryLiteral(f.sym, True)
        elif isinstance(f, Not) and isinstance(f.arg, Lit):
            lit = BinaryLiteral(f.arg.sym, False)
        else:
            raise ModelError("a product or indicator needs one binary (or Not(binary)), "
                             f"got the formula {d!r}")
        var = self.var_of(lit.sym)
        if var.kind not in BINARY_KINDS:
            raise ModelError(f"'{lit.sym}' is a {var.kind.value}, not a binary; declare it "
                             "with sys.binary()")
        return lit

    def var_of(self, sym: ca.SX) -> Var:
        """The declared variable that a scalar symbol belongs to."""
        for var in self.variables.values():
            for i in range(var.size):
                if ca.is_equal(var.sym[i], sym):
                    return var
        raise ModelError(f"'{sym}' is not a variable of system '{self.name}'")

    def product(self, d, expr, name: str | None = None) -> ca.SX:
        """Auxiliary ``z = d * expr`` for a binary ``d`` and an affine ``expr``.

        The big-M rows and their m, M come later from the bounds (reduction chain).
        Returns the symbol z (same number of rows as ``expr``).
        """
        lit = self._literal(d)
        e = as_column(expr, "product expression")
        name = name or self._fresh("z")
        z = self._add(name, e.numel(), None, None, Kind.AUX, origin=f"product {lit} * (...)")
        self.products.append(Product(self.variables[name], lit, e))
        self.evaluation.append(("product", name, lit, e))
        return z

    def ite(self, d, then_expr, else_expr, name: str | None = None) -> ca.SX:
        """``d ? then_expr : else_expr`` as ``d * then + (1 - d) * else`` (two products)."""
        name = name or self._fresh("ite")
        z1 = self.product(d, then_expr, name=f"{name}_then")
        z0 = self.product(Not(as_formula(d)), else_expr, name=f"{name}_else")
        return z1 + z0

    def indicator(self, lhs, rhs=0.0, *, binary=None, mode: str = "iff",
                  eps: float = 1e-6, name: str | None = None) -> ca.SX:
        """Link a binary to the linear condition ``lhs <= rhs``.

        Parameters
        ----------
        lhs, rhs : affine expressions
            The condition ``lhs <= rhs`` (rowwise).
        binary : binary symbol or ``Not(binary)``, optional
            Existing binary to link; when omitted an auxiliary binary is created and
            ``mode`` must be ``"iff"``.
        mode : {"iff", "implies"}
            ``"iff"``: [d = 1] <-> [lhs <= rhs] (scalar condition); ``"implies"``:
            [d = 1] -> [lhs <= rhs].
        eps : float
            Margin for the strict inequality of the false branch (``lhs >= rhs + eps``).

        Returns
        -------
        casadi.SX
            The binary.
        """
        if mode not in ("iff", "implies"):
            raise ModelError(f"indicator mode must be 'iff' or 'implies', got {mode!r}")
        if not eps >= 0:
            raise ModelError(f"indicator eps must be >= 0, got {eps}")
        g = as_column(lhs, "indicator condition") - as_column(rhs, "indicator condition")
        if mode == "iff" and g.numel() != 1:
            raise ModelError("an 'iff' indicator needs a scalar condition: [d=1] <-> [all rows] "
                             "needs one binary per row and a logic And; use mode='implies' or "
                             "one indicator per row")
        name = name or self._fresh("delta")
        if binary is None:
            if mode != "iff":
                raise ModelError("an indicator that creates its own binary must use mode='iff'")
            sym = self._add(name, 1, 0.0, 1.0, Kind.AUX_BINARY, origin="indicator")
            lit = BinaryLiteral(sym, True)
            self.evaluation.append(("indicator", name, g, eps))
        else:
            lit = self._literal(binary)
            sym = lit.sym
        self.indicators.append(Indicator(lit, g, float(eps), mode, name))
        return sym

    def add_logic(self, formula: Formula, name: str | None = None) -> None:
        """Require a propositional formula over binaries at every stage."""
        if not isinstance(formula, Formula):
            raise ModelError("add_logic takes a formula built from toolbox.hybrid.logic "
                             "(And, Or, Not, Implies, Iff, AtMostOne, ExactlyOne)")
        self.logic.append(LogicStatement(formula, name or self._fresh("logic")))

    def constraint(self, expr, lb=-np.inf, ub=np.inf, name: str | None = None,
                   terminal: bool = False) -> None:
        """Require ``lb <= expr <= ub`` at every stage (or at the terminal state only).

        ``expr`` must be affine in states and decision variables; ``lb``/``ub`` numbers or
        parameter expressions.  Terminal constraints may involve states, parameters and
        terminal auxiliaries (``auxiliary(..., terminal=True)``) only.
        """
        e = as_column(expr, "constraint")
        lo = _broadcast(as_column(lb, "constraint bound"), e.numel(), "lower bound")
        hi = _broadcast(as_column(ub, "constraint bound"), e.numel(), "upper bound")
        self.constraints.append(Constraint(e, lo, hi, name or self._fresh("con"), terminal))

    def set_dynamics(self, state: ca.SX, next_value) -> None:
        """Set ``state[k+1] = next_value`` (affine in states, inputs and auxiliaries)."""
        var = self._var_by_symbol(state)
        if var.kind is not Kind.STATE:
            raise ModelError(f"set_dynamics: '{var.name}' is a {var.kind.value}, not a state")
        e = as_column(next_value, f"dynamics of '{var.name}'")
        if e.numel() != var.size:
            raise DimensionError(f"dynamics of '{var.name}' must have {var.size} rows, got "
                                 f"{e.numel()}")
        self.dynamics[var.name] = e

    # ---- queries ------------------------------------------------------------------------
    def _var_by_symbol(self, sym) -> Var:
        for var in self.variables.values():
            if isinstance(sym, ca.SX) and sym.shape == var.sym.shape and ca.is_equal(sym,
                                                                                    var.sym):
                return var
        raise ModelError(f"{sym} is not a whole declared variable of system '{self.name}'")

    def _fresh(self, prefix: str) -> str:
        i = 0
        while f"{prefix}{i}" in self.variables or any(
                s.name == f"{prefix}{i}" for s in self.logic) or any(
                c.name == f"{prefix}{i}" for c in self.constraints):
            i += 1
        return f"{prefix}{i}"

    def of_kind(self, *kinds: Kind) -> list[Var]:
        """Declared variables of the given kinds, in declaration order."""
        return [v for v in self.variables.values() if v.kind in kinds]

    @property
    def states(self) -> list[Var]:
        """State variables."""
        return self.of_kind(Kind.STATE)

    @property
    def decisions(self) -> list[Var]:
        """Stage decision variables: inputs, binaries, auxiliary binaries, auxiliaries."""
        order = {k: i for i, k in enumerate(DECISION_KINDS)}
        return sorted(self.of_kind(*DECISION_KINDS), key=lambda v: order[v.kind])

    @property
    def terminal_decisions(self) -> list[Var]:
        """Decisions of the terminal stage N only (auxiliaries of terminal norm terms)."""
        return self.of_kind(Kind.TERMINAL_AUX)

    @property
    def parameters(self) -> list[Var]:
        """Parameter variables."""
        return self.of_kind(Kind.PARAMETER)

    @property
    def applied_inputs(self) -> list[Var]:
        """Inputs applied to a plant: continuous inputs, then binary inputs."""
        return self.of_kind(Kind.INPUT) + self.of_kind(Kind.BINARY)

    def check(self) -> None:
        """Raise a :class:`ModelError` if the declaration is incomplete."""
        missing = [v.name for v in self.states if v.name not in self.dynamics]
        if missing:
            raise ModelError(f"system '{self.name}': no dynamics for state(s) {missing}; call "
                             "sys.set_dynamics(x, expr)")
        if not self.states:
            raise ModelError(f"system '{self.name}' has no state; declare one with sys.state()")

    def pwa(self, regions, x, u=None, name: str = "pwa", eps: float = 0.0) -> ca.SX:
        """Piecewise-affine map over polyhedral regions (see :func:`toolbox.hybrid.pwa.pwa`)."""
        from .pwa import pwa

        return pwa(self, regions, x, u, name=name, eps=eps)


def _broadcast(e: ca.SX, n: int, what: str) -> ca.SX:
    if e.numel() == n:
        return e
    if e.numel() == 1:
        return ca.repmat(e, n, 1)
    raise DimensionError(f"constraint {what} has {e.numel()} entries for {n} rows")
