"""Propositional logic over binary variables.

Formulas are small immutable trees (``Lit``, ``Not``, ``And``, ``Or``, ``Implies``,
``Iff``, ``AtMostOne``, ``ExactlyOne``, ``AtLeastOne``).  Each operator has one function
that lowers it (cvxpy's canonicalisation pattern); general formulas go through conjunctive
normal form, and a clause ``l1 or l2 or ...`` becomes the linear row
``sum(pos d) + sum(1 - neg d) >= 1`` (Cavalier, Pardalos and Soyster 1990).
Cardinality operators map straight to one tight row.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import casadi as ca

from ..errors import ModelError


class Formula:
    """Base of logic formulas."""

    def __and__(self, other: object) -> Formula:
        return And(self, as_formula(other))

    def __or__(self, other: object) -> Formula:
        return Or(self, as_formula(other))

    def __invert__(self) -> Formula:
        return Not(self)

    def __rshift__(self, other: object) -> Formula:
        return Implies(self, as_formula(other))


@dataclass(frozen=True, eq=False)
class Lit(Formula):
    """A binary variable as a proposition (``True`` when it is 1)."""

    sym: ca.SX

    def __repr__(self) -> str:
        return str(self.sym)


@dataclass(frozen=True, eq=False)
class Not(Formula):
    """Negation."""

    arg: Formula

    def __init__(self, arg: object) -> None:
        object.__setattr__(self, "arg", as_formula(arg))


@dataclass(frozen=True, eq=False)
class _NAry(Formula):
    args: tuple[Formula, ...]

    def __init__(self, *args: object) -> None:
        flat = args[0] if len(args) == 1 and isinstance(args[0], (list, tuple)) else args
        if len(flat) == 0:
            raise ModelError(f"{type(self).__name__} needs at least one argument")
        object.__setattr__(self, "args", tuple(as_formula(a) for a in flat))


class And(_NAry):
    """Conjunction of formulas."""


class Or(_NAry):
    """Disjunction of formulas."""


class AtMostOne(_NAry):
    """At most one of the binaries is 1 (one row ``sum d <= 1``)."""


class ExactlyOne(_NAry):
    """Exactly one of the binaries is 1 (one row ``sum d == 1``)."""


class AtLeastOne(_NAry):
    """At least one of the binaries is 1 (one row ``sum d >= 1``)."""


@dataclass(frozen=True, eq=False)
class Implies(Formula):
    """``a`` implies ``b``."""

    a: Formula
    b: Formula

    def __init__(self, a: object, b: object) -> None:
        object.__setattr__(self, "a", as_formula(a))
        object.__setattr__(self, "b", as_formula(b))


@dataclass(frozen=True, eq=False)
class Iff(Formula):
    """``a`` if and only if ``b``."""

    a: Formula
    b: Formula

    def __init__(self, a: object, b: object) -> None:
        object.__setattr__(self, "a", as_formula(a))
        object.__setattr__(self, "b", as_formula(b))


def as_formula(x: object) -> Formula:
    """Wrap a scalar binary symbol as a literal; formulas pass through."""
    if isinstance(x, Formula):
        return x
    if isinstance(x, (ca.SX, ca.MX)) and x.numel() == 1 and x.is_symbolic():
        return Lit(x if isinstance(x, ca.SX) else x)
    raise ModelError(f"logic operands must be scalar binary symbols or formulas, got {x!r}; "
                     "index vector binaries, e.g. d[0]")


# ---- lowering -----------------------------------------------------------------------------
# A literal in a clause: (symbol, positive).  A clause: tuple of literals.

Literal = tuple[ca.SX, bool]
Clause = tuple[Literal, ...]


def _nnf(f: Formula, positive: bool = True) -> Formula:
    """Negation normal form: negations only on literals."""
    if isinstance(f, Lit):
        return f if positive else Not(f)
    if isinstance(f, Not):
        return _nnf(f.arg, not positive)
    if isinstance(f, And):
        parts = tuple(_nnf(a, positive) for a in f.args)
        return And(*parts) if positive else Or(*parts)
    if isinstance(f, Or):
        parts = tuple(_nnf(a, positive) for a in f.args)
        return Or(*parts) if positive else And(*parts)
    if isinstance(f, Implies):
        return _nnf(Or(Not(f.a), f.b), positive)
    if isinstance(f, Iff):
        return _nnf(And(Implies(f.a, f.b), Implies(f.b, f.a)), positive)
    if isinstance(f, (AtMostOne, ExactlyOne, AtLeastOne)):
        return _nnf(_cardinality_as_formula(f), positive)
    raise ModelError(f"unknown logic formula {f!r}")


def _cardinality_as_formula(f: _NAry) -> Formula:
    lits = f.args
    at_most = And(*[Or(Not(a), Not(b)) for a, b in itertools.combinations(lits, 2)]) \
        if len(lits) > 1 else None
    at_least = Or(*lits)
    if isinstance(f, AtLeastOne):
        return at_least
    if isinstance(f, AtMostOne):
        return at_most if at_most is not None else Or(lits[0], Not(lits[0]))
    return And(at_least, at_most) if at_most is not None else at_least


def _cnf(f: Formula) -> list[Clause]:
    """Clauses of a formula in negation normal form, by distribution."""
    if isinstance(f, Lit):
        return [((f.sym, True),)]
    if isinstance(f, Not):
        return [((f.arg.sym, False),)]  # NNF guarantees a literal here
    if isinstance(f, And):
        return [c for a in f.args for c in _cnf(a)]
    if isinstance(f, Or):
        parts = [_cnf(a) for a in f.args]
        if sum(len(p) for p in parts) > 4096:
            raise ModelError("logic formula too large for distribution into CNF; split it "
                             "into several sys.logic(...) statements")
        return [tuple(lit for c in combo for lit in c) for combo in itertools.product(*parts)]
    raise ModelError(f"unexpected formula in CNF conversion: {f!r}")


def _simplify(clause: Clause) -> Clause | None:
    """Drop duplicate literals; None for a tautology (d or not d)."""
    seen: dict[str, tuple[ca.SX, bool]] = {}
    for sym, pos in clause:
        key = sym.name()
        if key in seen and seen[key][1] != pos:
            return None
        seen[key] = (sym, pos)
    return tuple(seen.values())


@dataclass(frozen=True)
class LinearRow:
    """``lb <= sum(coef * d) <= ub`` over binaries (symbols kept for substitution)."""

    syms: tuple[ca.SX, ...]
    coefs: tuple[float, ...]
    lb: float
    ub: float
    origin: str

    def expr(self) -> ca.SX:
        """The row's left-hand side as an SX expression."""
        return sum((c * s for s, c in zip(self.syms, self.coefs, strict=False)), ca.SX(0))


def _card_row(f: _NAry, origin: str) -> LinearRow | None:
    if not all(isinstance(a, Lit) for a in f.args):
        return None
    syms = tuple(a.sym for a in f.args)
    coefs = (1.0,) * len(syms)
    n = float(len(syms))
    lb, ub = {AtMostOne: (0.0, 1.0), ExactlyOne: (1.0, 1.0), AtLeastOne: (1.0, n)}[type(f)]
    return LinearRow(syms, coefs, lb, ub, origin)


def to_rows(f: Formula, origin: str = "logic") -> list[LinearRow]:
    """Linear rows over binaries equivalent to ``f`` on {0, 1} points."""
    if isinstance(f, (AtMostOne, ExactlyOne, AtLeastOne)):
        row = _card_row(f, origin)
        if row is not None:
            return [row]
    if isinstance(f, And):
        return [r for a in f.args for r in to_rows(a, origin)]
    rows = []
    for clause in _cnf(_nnf(f)):
        clause = _simplify(clause)
        if clause is None:
            continue
        syms = tuple(s for s, _ in clause)
        coefs = tuple(1.0 if p else -1.0 for _, p in clause)
        n_neg = sum(1 for _, p in clause if not p)
        # sum(pos) + sum(1 - neg) >= 1  <=>  sum(pos) - sum(neg) >= 1 - n_neg
        rows.append(LinearRow(syms, coefs, 1.0 - n_neg, float("inf"), origin))
    return rows


def literals(f: Formula) -> list[ca.SX]:
    """All binary symbols in a formula."""
    if isinstance(f, Lit):
        return [f.sym]
    if isinstance(f, Not):
        return literals(f.arg)
    if isinstance(f, (Implies, Iff)):
        return literals(f.a) + literals(f.b)
    return [s for a in f.args for s in literals(a)]
