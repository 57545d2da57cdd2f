"""The Bemporad-Morari MLD form of a reduced hybrid system.

    x+ = A x + B1 u + B2 delta + B3 z + B5
    E2 delta + E3 z <= E1 u + E4 x + E5

with u the continuous inputs, delta all binaries (inputs and auxiliary) and z the
continuous auxiliaries.  Rows with both bounds finite appear twice (once per side);
equalities likewise.  Coefficients that depend on parameters are evaluated at the given
stage parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .hybrid.variables import BINARY_KINDS, Kind
from .reductions.stage import StageModel


@dataclass(frozen=True)
class MLD:
    """MLD matrices with the labels of their columns."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    B3: np.ndarray
    B5: np.ndarray
    E1: np.ndarray
    E2: np.ndarray
    E3: np.ndarray
    E4: np.ndarray
    E5: np.ndarray
    x_labels: tuple[str, ...]
    u_labels: tuple[str, ...]
    delta_labels: tuple[str, ...]
    z_labels: tuple[str, ...]

    def __str__(self) -> str:
        with np.printoptions(precision=4, suppress=True, linewidth=120):
            parts = [f"MLD: x = {list(self.x_labels)}, u = {list(self.u_labels)}, "
                     f"delta = {list(self.delta_labels)}, z = {list(self.z_labels)}",
                     "x+ = A x + B1 u + B2 delta + B3 z + B5",
                     "E2 delta + E3 z <= E1 u + E4 x + E5"]
            for name in ("A", "B1", "B2", "B3", "B5", "E1", "E2", "E3", "E4", "E5"):
                parts.append(f"{name} =\n{getattr(self, name)}")
        return "\n".join(parts)


def mld_form(sm: StageModel, p: np.ndarray) -> MLD:
    """MLD matrices of a lowered stage model at stage parameters ``p``."""
    X = ca.SX.sym("x", sm.nx)
    V = ca.SX.sym("v", sm.nv)
    xn, g, lbg, ubg, _ = sm.F(X, V, ca.DM(np.asarray(p, float).reshape(-1, 1)))
    kinds = np.concatenate([[v.kind] * v.size for v in sm.v_vars]) if sm.v_vars else []
    iu = [i for i, k in enumerate(kinds) if k is Kind.INPUT]
    idl = [i for i, k in enumerate(kinds) if k in BINARY_KINDS]
    iz = [i for i, k in enumerate(kinds) if k is Kind.AUX]
    jac = ca.Function("mld_coefficients", [X, V], [ca.jacobian(xn, X), ca.jacobian(xn, V),
                                      ca.substitute(xn, ca.vertcat(X, V), 0 * ca.vertcat(X, V)),
                                      ca.jacobian(g, X), ca.jacobian(g, V),
                                      ca.substitute(g, ca.vertcat(X, V), 0 * ca.vertcat(X, V)),
                                      lbg, ubg])
    Ax, Av, c, Gx, Gv, g0, lo, hi = (np.array(o) for o in jac(np.zeros(sm.nx), np.zeros(sm.nv)))
    lo, hi, g0 = lo.reshape(-1), hi.reshape(-1), g0.reshape(-1)
    # rows  g <= hi  ->  Gv v <= -Gx x + hi - g0 ;  g >= lo  ->  -Gv v <= Gx x - lo + g0
    up, dn = np.isfinite(hi), np.isfinite(lo)
    Lv = np.vstack([Gv[up], -Gv[dn]])
    Lx = np.vstack([-Gx[up], Gx[dn]])
    L5 = np.concatenate([hi[up] - g0[up], -lo[dn] + g0[dn]])
    labels = [f"{v.label(i)}" for v in sm.v_vars for i in range(v.size)]
    xl = [f"{v.label(i)}" for v in sm.x_vars for i in range(v.size)]
    return MLD(A=Ax, B1=Av[:, iu], B2=Av[:, idl], B3=Av[:, iz], B5=c.reshape(-1),
               E1=-Lv[:, iu], E2=Lv[:, idl], E3=Lv[:, iz], E4=Lx, E5=L5,
               x_labels=tuple(xl), u_labels=tuple(labels[i] for i in iu),
               delta_labels=tuple(labels[i] for i in idl), z_labels=tuple(labels[i] for i in iz))
