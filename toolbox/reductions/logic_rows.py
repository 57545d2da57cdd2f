"""Logic to linear rows: every formula of the declaration becomes rows over binaries."""

from __future__ import annotations

import casadi as ca

from ..hybrid.logic import to_rows
from ..hybrid.system import Constraint
from .chain import HybridOCP, Reduction


class LogicToRows(Reduction):
    """Replace each :class:`LogicStatement` by its propositional-calculus rows."""

    name = "logic to rows"

    def accepts(self, problem) -> bool:
        return isinstance(problem, HybridOCP) and bool(problem.system.logic)

    def apply(self, problem: HybridOCP):
        out = problem.copy()
        for stmt in out.system.logic:
            for i, row in enumerate(to_rows(stmt.formula, stmt.name)):
                out.system.constraints.append(Constraint(
                    ca.vec(row.expr()), ca.SX(row.lb), ca.SX(row.ub), f"{stmt.name}#{i}"))
        out.system.logic = []
        return out, None
