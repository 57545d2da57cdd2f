"""Presolve on the declaration: eliminate a factor that lives only inside its product.

If a continuous variable ``f`` enters the problem only through ``z = d * (c * f)``
(elementwise, ``c`` constant and nonzero) and through a separable convex cost that is
minimal at ``f = 0`` (``0`` within its bounds), then ``f`` can be replaced by ``z / c``:
when ``d = 1`` the two are equivalent, and when ``d = 0`` the optimal ``f`` is 0 and
``z = 0``.  ``f``'s bounds move onto ``z`` as ``m d <= z <= M d``, the two rows that tie
``z`` to ``f`` disappear, and so does ``f``.  For the paper's ``z = d2 Ts f`` this halves
the big-M rows and drops ``n N`` variables (a 4x faster branch and bound was measured).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..hybrid.affine import constant_value
from ..hybrid.variables import Kind
from .chain import HybridOCP, Reduction


@dataclass(frozen=True)
class Elimination:
    """Record of one elimination: ``factor[col[i]] = z[i] / coef[i]``."""

    factor: str
    z: str
    col: tuple[int, ...]
    coef: tuple[float, ...]
    size: int


def _zero_everywhere(expr: ca.SX, syms: ca.SX, rng: np.random.Generator) -> bool:
    """True if the (polynomial, low degree) expression vanishes at random points."""
    if expr.numel() == 0 or expr.nnz() == 0:
        return True
    fun = ca.Function("probe", [syms], [ca.densify(expr)])
    for _ in range(3):
        if np.max(np.abs(np.array(fun(rng.standard_normal(syms.numel()))))) > 1e-12:
            return False
    return True


class ProductFactorElimination(Reduction):
    """Eliminate continuous factors that enter only through their product with a binary."""

    name = "product-factor elimination"

    def accepts(self, problem) -> bool:
        return isinstance(problem, HybridOCP) and bool(problem.system.products)

    def apply(self, problem: HybridOCP):
        out = problem.copy()
        records = []
        for k, prod in enumerate(list(out.system.products)):
            rec = self._try(out, k, prod)
            if rec is not None:
                records.append(rec)
        return out, records

    def _try(self, ocp: HybridOCP, k: int, prod):
        sysm = ocp.system
        if prod.expr is None:
            return None
        deps = [v for v in sysm.variables.values() if ca.depends_on(prod.expr, ca.vec(v.sym))]
        if len(deps) != 1 or deps[0].kind not in (Kind.INPUT, Kind.AUX):
            return None
        f = deps[0]
        fs = ca.vec(f.sym)
        J = constant_value(ca.jacobian(prod.expr, fs), "product coefficient") \
            if not ca.depends_on(ca.jacobian(prod.expr, fs), fs) else None
        if J is None or not _zero_everywhere(ca.substitute(prod.expr, fs, 0 * fs), fs,
                                              np.random.default_rng(0)):
            return None
        J = np.atleast_2d(J)
        cols = [np.flatnonzero(row) for row in J]
        if any(c.size != 1 for c in cols) or len({int(c[0]) for c in cols}) != f.size \
                or J.shape[0] != f.size:
            return None
        col = tuple(int(c[0]) for c in cols)
        coef = tuple(float(J[i, col[i]]) for i in range(f.size))
        if not np.all((f.lb <= 0) & (f.ub >= 0)):
            return None
        # z inherits f's box as m d <= z <= M d: with an infinite bound, d = 0 would no
        # longer force z = 0; leave the product to BigM, which names the missing bound
        if not np.all(np.isfinite(f.lb) & np.isfinite(f.ub)):
            return None
        if not self._only_in_product(ocp, k, f, fs):
            return None
        # f_j = z_i / c_i ; bounds of z from those of c_i f_j
        z = prod.z
        lo = np.array([min(coef[i] * f.lb[col[i]], coef[i] * f.ub[col[i]]) for i in range(z.size)])
        hi = np.array([max(coef[i] * f.lb[col[i]], coef[i] * f.ub[col[i]]) for i in range(z.size)])
        subst = ca.SX.zeros(f.size)
        for i in range(z.size):
            subst[col[i]] = z.sym[i] / coef[i]
        ocp.cost.stage = [ca.substitute(t, fs, subst) for t in ocp.cost.stage]
        sysm.products[k] = replace(prod, expr=None, eliminated_m=lo, eliminated_M=hi)
        del sysm.variables[f.name]
        return Elimination(f.name, z.name, col, coef, f.size)

    @staticmethod
    def _only_in_product(ocp: HybridOCP, k: int, f, fs: ca.SX) -> bool:
        sysm = ocp.system
        others = [e for e in sysm.dynamics.values()]
        others += [e for c in sysm.constraints for e in (c.expr, c.lb, c.ub)]
        others += [i.g for i in sysm.indicators]
        others += [p.expr for j, p in enumerate(sysm.products) if j != k and p.expr is not None]
        others += list(ocp.cost.terminal)
        # a norm term would need the substitution inside its epigraph rows: keep f
        others += [e for t in ocp.cost.norms for e in (t.expr, t.ref)]
        if any(ca.depends_on(e, fs) for e in others):
            return False
        if any(ca.depends_on(ca.vec(s.binary), fs) for s in ocp.cost.switching):
            return False
        # the stage cost must be separable in f and minimal at f = 0
        cost = ocp.cost.stage_expr()
        rest = ca.vertcat(*[ca.vec(v.sym) for v in sysm.variables.values() if v.name != f.name])
        grad = ca.gradient(cost, fs)
        rng = np.random.default_rng(1)
        allsym = ca.vertcat(fs, rest)
        cross = ca.jacobian(grad, rest)
        g0 = ca.substitute(grad, fs, 0 * fs)
        hess = ca.hessian(cost, fs)[0]
        third = ca.jacobian(ca.vec(hess), allsym)
        return (_zero_everywhere(cross, allsym, rng) and _zero_everywhere(g0, allsym, rng)
                and _zero_everywhere(third, allsym, rng))

    def invert(self, variables: dict, inverse_data) -> dict:
        out = dict(variables)
        for rec in inverse_data or []:
            z = np.asarray(out[rec.z])
            f = np.zeros(z.shape[:-1] + (rec.size,))
            count = len(rec.coef)            # factor[col[i]] = z[i] / coef[i], at once
            f[..., list(rec.col[:count])] = z[..., :count] / np.array(rec.coef)
            out[rec.factor] = f
        return out
