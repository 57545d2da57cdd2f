"""From the symbolic unrolled problem to numeric MIQP data, with CasADi functions built once."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import DimensionError, NonlinearError
from ..miqp import MIQP
from .unroll import ParametricQP


class ParametricMIQP:
    """Evaluates ``p -> (H, f, c, A, lbA, ubA)`` of a :class:`ParametricQP`.

    The Hessian, gradient and Jacobian are derived symbolically once and wrapped in one
    CasADi function (expanded to SX), so each control step costs one function call.
    """

    def __init__(self, qp: ParametricQP) -> None:
        self.qp = qp
        w, p, J, g, lbg, ubg = _as_sx(qp)
        H, grad = ca.hessian(J, w)
        if ca.depends_on(H, w):
            raise NonlinearError("the unrolled cost is not quadratic in the decisions")
        A = ca.jacobian(g, w)
        if ca.depends_on(A, w):
            raise NonlinearError("the unrolled constraints are not affine in the decisions")
        probe = ca.Function("probe", [w, p], [H, grad, J, A, g, lbg, ubg])
        outs = [ca.densify(o) for o in probe(ca.SX.zeros(w.shape), p)]
        self.function = ca.Function("miqp_data", [p], outs, ["p"],
                                    ["H", "f", "c", "A", "g0", "lbg", "ubg"])
        self.n = int(w.numel())
        self.n_p = int(p.numel())

    def __call__(self, pvec: np.ndarray) -> MIQP:
        """The numeric MIQP at parameter vector ``pvec``."""
        pvec = np.asarray(pvec, float).reshape(-1)
        if pvec.size != self.n_p:
            raise DimensionError(f"parameter vector must have {self.n_p} entries, got "
                                 f"{pvec.size}")
        H, f, c, A, g0, lbg, ubg = (np.array(o) for o in self.function(pvec))
        g0 = g0.reshape(-1)
        qp = self.qp
        return MIQP(H=0.5 * (H + H.T), f=f.reshape(-1), c=float(c.reshape(-1)[0]),
                    A=A.reshape(-1, self.n),
                    lbA=lbg.reshape(-1) - g0, ubA=ubg.reshape(-1) - g0, lbx=qp.lbw, ubx=qp.ubw,
                    binary=qp.binary, binary_stage=qp.binary_stage,
                    binary_names=qp.binary_names, labels=qp.labels,
                    meta={"row_names": qp.row_names, "formulation": qp.formulation})


def _as_sx(qp: ParametricQP):
    """The problem's expressions over SX symbols (Opti builds MX; SX is exact and fast)."""
    if isinstance(qp.w, ca.SX):
        return qp.w, qp.p, qp.J, qp.g, qp.lbg, qp.ubg
    fun = ca.Function("qp", [qp.w, qp.p], [qp.J, qp.g, qp.lbg, qp.ubg]).expand()
    w = ca.SX.sym("w", qp.w.numel())
    p = ca.SX.sym("p", qp.p.numel())
    return (w, p, *fun(w, p))
