"""From the symbolic unrolled problem to numeric MIQP data, with CasADi functions built once.

:class:`MatrixStuffing` is the chain's link (cvxpy's name for the step from a problem to
the matrices a solver takes): it makes the :class:`ParametricMIQP`, whose decisions are
the unrolled problem's, so it inverts as the identity.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..buffers import bind_buffers
from ..errors import DimensionError, NonlinearError
from ..miqp import MIQP
from .chain import Reduction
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
        self.m = int(g.numel())
        # one flat output evaluated through CasADi's buffer interface: no per-call
        # conversion of seven DMs (about 30 us per output otherwise)
        flat = ca.vertcat(*[ca.vec(o) for o in outs])
        self._flat = ca.Function("miqp_data_flat", [p], [flat])
        self._pbuf = np.zeros(self.n_p)
        self._out = np.zeros(int(flat.numel()))
        self.use_function(self._flat)

    @property
    def flat_function(self) -> ca.Function:
        """``p -> [H; f; c; A; g0; lbg; ubg]`` stacked (each column-major), the function
        evaluated every step (the chain's ``Compile`` link compiles it)."""
        return self._flat

    def use_function(self, fn: ca.Function) -> None:
        """Evaluate the data through ``fn``, a function equal to :attr:`flat_function`
        (e.g. its compiled C, ``casadi.external``)."""
        if fn.size_in(0) != self._flat.size_in(0) or fn.nnz_out(0) != self._out.size:
            raise DimensionError(f"use_function: {fn} does not match {self._flat}")
        self._buf, self._trigger = bind_buffers(fn, (self._pbuf,), (self._out,))
        self._evaluator = fn                    # keeps the external library loaded

    @property
    def out_buffer(self) -> np.ndarray:
        """The flat output array every evaluation writes (read it right after
        :meth:`evaluate`)."""
        return self._out

    def evaluate(self, pvec: np.ndarray) -> None:
        """Evaluate the data at ``pvec`` into :attr:`out_buffer`."""
        pvec = np.asarray(pvec, float).reshape(-1)
        if pvec.size != self.n_p:
            raise DimensionError(f"parameter vector must have {self.n_p} entries, got "
                                 f"{pvec.size}")
        self._pbuf[:] = pvec
        self._trigger()

    def __call__(self, pvec: np.ndarray) -> MIQP:
        """The numeric MIQP at parameter vector ``pvec``."""
        self.evaluate(pvec)
        n, m, o = self.n, self.m, self._out
        sizes = np.cumsum([0, n * n, n, 1, m * n, m, m, m])
        H, f, c, A, g0, lbg, ubg = (o[sizes[i]:sizes[i + 1]] for i in range(7))
        H = H.reshape(n, n, order="F")
        qp = self.qp
        return MIQP.trusted(H=0.5 * (H + H.T), f=f.copy(), c=float(c[0]),
                    A=A.reshape(m, n, order="F").copy(),
                    lbA=lbg - g0, ubA=ubg - g0, lbx=qp.lbw, ubx=qp.ubw,
                    binary=qp.binary, binary_stage=qp.binary_stage,
                    binary_names=qp.binary_names, labels=qp.labels,
                    meta={"row_names": qp.row_names, "formulation": qp.formulation})


class MatrixStuffing(Reduction):
    """The unrolled problem as numeric MIQP data for a parameter vector
    (:class:`ParametricMIQP`)."""

    name = "matrix stuffing"

    def accepts(self, problem) -> bool:
        return isinstance(problem, ParametricQP)

    def apply(self, problem: ParametricQP):
        return ParametricMIQP(problem), None


def _as_sx(qp: ParametricQP):
    """The problem's expressions over SX symbols (Opti builds MX; SX is exact and fast)."""
    if isinstance(qp.w, ca.SX):
        return qp.w, qp.p, qp.J, qp.g, qp.lbg, qp.ubg
    fun = ca.Function("qp", [qp.w, qp.p], [qp.J, qp.g, qp.lbg, qp.ubg]).expand()
    w = ca.SX.sym("w", qp.w.numel())
    p = ca.SX.sym("p", qp.p.numel())
    return (w, p, *fun(w, p))
