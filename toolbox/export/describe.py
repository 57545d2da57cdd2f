"""What the exported step needs from a :class:`~toolbox.mpc.HybridMPC` (its *description*).

The description holds the CasADi data function ``p -> (Hreg, freg, H, f, c, A', lbA,
ubA)`` — the MIQP data of :class:`~toolbox.reductions.parametric.ParametricMIQP` plus the
regularised cost handed to DAQP's branch and bound in C
(:func:`~toolbox.export.regularise.regularised_cost`) — and the constant layout: simple
bounds, binaries, the positions of the applied inputs among the stage-0 decisions.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..backends.common import BINARY_CURVATURE, binary_bounds
from ..reductions.eliminate import Elimination, ProductFactorElimination
from ..reductions.unroll import n_previous
from .errors import ExportError
from .regularise import CONTINUOUS_EPS, regularised_cost

#: Bumped when the generated code changes (part of the regeneration hash).
GENERATOR_VERSION = "5"


@dataclass
class Description:
    """The exported controller's data and layout (see the module docstring)."""

    function: ca.Function
    nx: int
    n_params: int                 # entries of the parameter vector after x0
    n: int
    m: int
    lbw: np.ndarray
    ubw: np.ndarray
    sense: np.ndarray             # DAQP sense of the simple bounds (16 binary, 5 fixed)
    binary: np.ndarray
    continuous: np.ndarray
    u_index: np.ndarray           # positions in w of the applied inputs at stage 0
    u_scale: np.ndarray           # u0 = w[u_index] * u_scale (1 / c for f = z / c)
    lbx0: np.ndarray
    ubx0: np.ndarray
    bias_zero: bool               # only binaries regularised: the leaf is exact
    horizon: int
    n_modes_per_stage: int
    input_names: list[str]
    state_names: list[str]
    mode_names: list[str]
    layout: list = field(default_factory=list)    # (name, shape, size, start) per stage
    n_stage_params: int = 0
    previous_index: list[int] = field(default_factory=list)   # positions in w
    options: dict = field(default_factory=dict)
    binary_stage: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # of binary

    def digest(self, extra: bytes = b"") -> str:
        """Hash of the controller: the function's serialisation, the layout and options."""
        h = hashlib.sha256()
        h.update(GENERATOR_VERSION.encode())
        h.update(self.function.serialize().encode())
        for a in (self.lbw, self.ubw, self.sense, self.binary, self.u_index, self.u_scale,
                  self.lbx0,
                  self.ubx0):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps(self.options, sort_keys=True, default=str).encode())
        h.update(extra)
        return h.hexdigest()


def _eliminations(mpc) -> dict[str, Elimination]:
    """Records of the product-factor elimination, by eliminated factor name."""
    return {rec.factor: rec for rec in mpc.chain.inverse_of(ProductFactorElimination) or []}


def _applied_input_index(mpc) -> tuple[np.ndarray, np.ndarray]:
    """Positions in w of the applied inputs (continuous, then binary) at stage 0, and the
    factor each is multiplied by: 1, or ``1 / c`` for a factor ``f`` that the
    product-factor elimination replaced by ``z = c f`` (``f = z / c``, the reduction's
    own inverse; ``z = 0`` gives ``f = 0`` when the binary is off)."""
    slices = mpc.stage.v_slices()
    v0 = np.asarray(mpc.qp.v_index[0])
    eliminated = _eliminations(mpc)
    idx: list[int] = []
    scale: list[float] = []
    for v in mpc.system.applied_inputs:
        if v.name in slices:
            sl = slices[v.name]
            if sl.stop - sl.start != v.size:
                raise ExportError(f"the applied input '{v.name}' changed size in the "
                                  "reduction; export with HybridMPC(..., eliminate=False)")
            idx.extend(v0[sl].tolist())
            scale.extend([1.0] * v.size)
            continue
        rec = eliminated.get(v.name)
        if rec is None or rec.z not in slices:
            raise ExportError(f"the applied input '{v.name}' is not a decision of the "
                              "reduced problem and no elimination record maps it back; "
                              "export an mpc built with HybridMPC(..., eliminate=False)")
        zpos = v0[slices[rec.z]]
        for j in range(v.size):
            i = rec.col.index(j)
            idx.append(int(zpos[i]))
            scale.append(1.0 / rec.coef[i])
    return np.asarray(idx, dtype=int), np.asarray(scale, dtype=float)


def describe(mpc, params: Mapping | None = None) -> Description:
    """The description of ``mpc`` (parameters ``params`` give the nominal point at which
    the regularisation is checked when the Hessian depends on the parameters).

    Raises
    ------
    ExportError
        For a sparse formulation whose applied inputs were eliminated, or a parametric
        Hessian that needs the continuous regularisation.
    """
    data = mpc.data
    qp = mpc.qp
    p = ca.SX.sym("p", data.n_p)
    H, f, c, A, g0, lbg, ubg = data.function(p)
    H = 0.5 * (H + H.T)
    lbx0 = np.asarray(mpc.stage.lbx, float)
    ubx0 = np.asarray(mpc.stage.ubx, float)
    x_nom = np.clip(np.zeros(mpc.stage.nx), lbx0, ubx0)
    nominal = data(mpc.parameter_vector(x_nom, params))
    lo, hi = binary_bounds(nominal)
    binary = np.asarray(qp.binary, dtype=int)
    free = binary[lo < hi]
    Hreg_nom, freg_nom, bias = regularised_cost(nominal, free)
    if not ca.depends_on(H, p):
        Hreg = ca.SX(ca.DM(np.array(Hreg_nom)))
        freg = f + ca.DM(freg_nom - nominal.f)
    else:
        if bias != 0.0:
            raise ExportError("the Hessian depends on the parameters and has "
                              "zero-curvature continuous directions: the export only "
                              "regularises binaries for a parametric Hessian")
        scale = ca.fmax(1.0, ca.mmax(ca.fabs(ca.diag(H))))
        e = np.zeros(data.n)
        e[free] = BINARY_CURVATURE
        Hreg = H + ca.diag(ca.DM(e)) * scale
        freg = f - 0.5 * ca.DM(e) * scale
    outs = [Hreg, freg, H, f, c, A.T, lbg - g0, ubg - g0]
    fun = ca.Function("data", [p], [ca.densify(o) for o in outs], ["p"],
                      ["Hreg", "freg", "H", "f", "c", "At", "lbA", "ubA"])
    lbw, ubw = np.array(qp.lbw, float), np.array(qp.ubw, float)
    lbw[binary], ubw[binary] = lo, hi
    sense = np.zeros(data.n, dtype=int)
    sense[lbw == ubw] = 5
    sense[free] = 16
    continuous = np.setdiff1d(np.arange(data.n), binary)
    v0 = np.asarray(qp.v_index[0])
    u_index, u_scale = _applied_input_index(mpc)
    layout = [list(row) for row in mpc.parameter_layout()]
    return Description(
        function=fun, nx=mpc.stage.nx, n_params=data.n_p - mpc.stage.nx, n=data.n,
        m=data.m, lbw=lbw, ubw=ubw, sense=sense, binary=binary, continuous=continuous,
        u_index=u_index, u_scale=u_scale, lbx0=lbx0, ubx0=ubx0, bias_zero=bias == 0.0,
        horizon=mpc.horizon, n_modes_per_stage=binary.size // mpc.horizon,
        input_names=mpc.input_names, state_names=mpc.state_names,
        mode_names=list(qp.binary_names), layout=layout, n_stage_params=mpc.stage.np_,
        previous_index=[int(v0[i]) for i, _, use in mpc.stage.switching if use][
            :n_previous(mpc.stage)],
        binary_stage=np.asarray(qp.binary_stage, dtype=int),
        options={"formulation": mpc.formulation, "horizon": mpc.horizon,
                 "binary_eps": BINARY_CURVATURE, "continuous_eps": CONTINUOUS_EPS})
