"""Exact one-step evaluation of a declared hybrid system (the plant of a closed loop).

Auxiliary variables are computed from their definitions, in declaration order:
products ``z = d * e``, indicator binaries ``d = [g <= 0]`` and PWA region binaries (the
first region that contains the point).  This does not go through big-M, so it is an
independent check of the MPC's prediction model.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from ..errors import DimensionError, ModelError
from .variables import Kind


def _eval(fun: ca.Function, vals: np.ndarray) -> np.ndarray:
    return np.array(fun(vals)).reshape(-1)


class SystemStep:
    """``x_next = step(x, u, params)`` for a :class:`HybridSystem`.

    ``u`` holds the applied inputs: continuous inputs, then binary inputs, in declaration
    order (see ``HybridSystem.applied_inputs``).
    """

    def __init__(self, system, tol: float = 1e-9) -> None:
        system.check()
        user_aux = [v.name for v in system.of_kind(Kind.AUX)
                    if v.origin == "declared"]
        if user_aux:
            raise ModelError(f"auxiliaries {user_aux} have no defining rule, so the system "
                             "cannot be stepped exactly; give the simulator a plant function")
        self.system, self.tol = system, tol
        self.vars = list(system.variables.values())
        self.all = ca.vertcat(*[ca.vec(v.sym) for v in self.vars])
        self.slices, i = {}, 0
        for v in self.vars:
            self.slices[v.name] = slice(i, i + v.size)
            i += v.size
        self.rules = [self._compile(r) for r in system.evaluation]
        nxt = ca.vertcat(*[system.dynamics[v.name] for v in system.states])
        self.next = ca.Function("next_state", [self.all], [nxt])

    def _compile(self, rule):
        kind = rule[0]
        if kind == "product":
            _, name, lit, e = rule
            return kind, name, lit, ca.Function("rule_expr", [self.all], [e])
        if kind == "indicator":
            _, name, g, _eps = rule
            return kind, name, None, ca.Function("rule_expr", [self.all], [g])
        _, names, gs = rule
        return kind, names, None, [ca.Function("rule_expr", [self.all], [g]) for g in gs]

    def __call__(self, x, u, params: Mapping | None = None) -> np.ndarray:
        vals = np.zeros(self.all.numel())
        x = np.asarray(x, float).reshape(-1)
        u = np.asarray(u, float).reshape(-1)
        self._fill(vals, self.system.states, x, "x")
        self._fill(vals, self.system.applied_inputs, u, "u")
        params = dict(params or {})
        for v in self.system.parameters:
            if v.name not in params:
                raise ModelError(f"plant step needs parameter '{v.name}'")
            vals[self.slices[v.name]] = np.asarray(params[v.name], float).reshape(-1, order="F")
        for kind, name, lit, fun in self.rules:
            if kind == "product":
                vals[self.slices[name]] = self._lit(vals, lit) * _eval(fun, vals)
            elif kind == "indicator":
                vals[self.slices[name]] = float(_eval(fun, vals)[0] <= self.tol)
            else:
                self._pwa(vals, name, [_eval(f, vals) for f in fun])
        return np.array(self.next(vals)).reshape(-1)

    def _lit(self, vals: np.ndarray, lit) -> float:
        for v in self.vars:
            for i in range(v.size):
                if ca.is_equal(v.sym[i], lit.sym):
                    d = vals[self.slices[v.name]][i]
                    return d if lit.positive else 1.0 - d
        raise ModelError(f"binary {lit.sym} not found")

    def _pwa(self, vals: np.ndarray, names: list[str], gs: list[np.ndarray]) -> None:
        inside = [j for j, g in enumerate(gs) if np.all(g <= self.tol)]
        chosen = inside[0] if inside else None
        if chosen is None:
            raise ModelError("the state lies in none of the PWA regions; the regions must "
                             "cover the state space")
        for j, nm in enumerate(names):
            vals[self.slices[nm]] = float(j == chosen)

    def _fill(self, vals, vars_, vec, what) -> None:
        n = sum(v.size for v in vars_)
        if vec.size != n:
            raise DimensionError(f"plant step: {what} must have {n} entries, got {vec.size}")
        i = 0
        for v in vars_:
            vals[self.slices[v.name]] = vec[i:i + v.size]
            i += v.size
