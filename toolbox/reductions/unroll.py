"""Horizon unrolling: condensed (states eliminated) and sparse (states kept, CasADi Opti).

Both produce a :class:`ParametricQP` over the same parameter vector
``[x0; p_0; ...; p_N; previous binaries; previous-on flag]`` and give the same optimum.
:class:`Unroll` is the chain's link, and the one place the horizon N is stored; its
inverse (:class:`Trajectories`) turns a decision vector and a parameter vector back into
named state and decision trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..buffers import bind_buffers
from ..errors import ModelError
from .chain import MIQPPoint, Reduction
from .stage import StageModel


@dataclass
class ParametricQP:
    """A symbolic MIQP in decisions ``w`` and parameters ``p`` (SX or MX).

    Attributes
    ----------
    w, p : casadi.SX or casadi.MX
    J, g, lbg, ubg : cost and rows ``lbg(p) <= g(w, p) <= ubg(p)``
    lbw, ubw : numeric simple bounds of w
    binary, binary_stage, binary_names : the binaries of w with their stage and name
    labels : a name for each entry of w
    v_index : (N, nv) positions of each stage's decisions in w
    states : Function ``(w, p) -> X`` with X of shape (nx, N + 1)
    formulation : ``"condensed"`` or ``"sparse"``
    t_index : (nt,) positions of the terminal decisions in w (the last entries of w)
    """

    w: object
    p: object
    J: object
    g: object
    lbg: object
    ubg: object
    lbw: np.ndarray
    ubw: np.ndarray
    binary: np.ndarray
    binary_stage: np.ndarray
    binary_names: tuple[str, ...]
    labels: tuple[str, ...]
    v_index: np.ndarray
    states: ca.Function
    formulation: str
    row_names: tuple[str, ...]
    t_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def horizon(self) -> int:
        """Number of stages N (the rows of ``v_index``)."""
        return int(self.v_index.shape[0])


def parameter_size(sm: StageModel, horizon: int) -> int:
    """Length of the parameter vector of the problem unrolled over ``horizon`` stages."""
    return sm.nx + (horizon + 1) * sm.np_ + n_previous(sm) + 1


def n_previous(sm: StageModel) -> int:
    """Number of switching terms that compare with the previously applied binary."""
    return sum(1 for _, _, prev in sm.switching if prev)


def _switching_cost(sm: StageModel, Vs, prev, active):
    J = 0
    j = 0
    for i, w, use_prev in sm.switching:
        for k in range(len(Vs) - 1):
            J += w * (Vs[k][i] - Vs[k + 1][i]) ** 2
        if use_prev:
            J += active * w * (Vs[0][i] - prev[j]) ** 2
            j += 1
    return J


def _binary_info(sm: StageModel, v_index: np.ndarray):
    bmask = sm.v_binary
    names_v = [f"{v.label(i)}" for v in sm.v_vars for i in range(v.size)]
    binary, stage, names = [], [], []
    for k in range(v_index.shape[0]):
        for i in np.flatnonzero(bmask):
            binary.append(int(v_index[k, i]))
            stage.append(k)
            names.append(names_v[i])
    return np.array(binary, int), np.array(stage, int), tuple(names[: int(bmask.sum())])


def unroll_condensed(sm: StageModel, horizon: int) -> ParametricQP:
    """States eliminated by forward substitution (the paper's eq. 8), SX throughout."""
    N, nx, nv, npar = horizon, sm.nx, sm.nv, sm.np_
    x0 = ca.SX.sym("x0", nx)
    Ps = [ca.SX.sym(f"p{k}", npar) for k in range(N + 1)]
    prev = ca.SX.sym("prev", n_previous(sm))
    active = ca.SX.sym("prev_on")
    Vs = [ca.SX.sym(f"v{k}", nv) for k in range(N)]
    Tv = ca.SX.sym("t", sm.nt)
    x, X = x0, [x0]
    g, lbg, ubg, rows = [], [], [], []
    J = 0
    finite = np.flatnonzero(np.isfinite(sm.lbx) | np.isfinite(sm.ubx))
    for k in range(N):
        xn, gk, lk, uk, lcost = sm.F(x, Vs[k], Ps[k])
        g.append(gk), lbg.append(lk), ubg.append(uk)
        rows += [f"{r}@{k}" for r in sm.row_names]
        J += lcost
        if finite.size:
            g.append(xn[finite]), lbg.append(ca.DM(sm.lbx[finite])), ubg.append(
                ca.DM(sm.ubx[finite]))
            rows += [f"bound {sm.x_labels(k + 1)[i]}" for i in finite]
        x = xn
        X.append(x)
    gN, lN_, uN, lcostN = sm.T(x, Tv, Ps[N])
    g.append(gN), lbg.append(lN_), ubg.append(uN)
    rows += [f"terminal[{i}]" for i in range(gN.numel())]
    J += lcostN + _switching_cost(sm, Vs, prev, active)
    w = ca.vertcat(*Vs, Tv)
    p = ca.vertcat(x0, *Ps, prev, active)
    v_index = np.arange(N * nv).reshape(N, nv)
    labels = tuple(lab for k in range(N) for lab in sm.v_labels(k)) + tuple(sm.t_labels(N))
    states = ca.Function("states", [w, p], [ca.horzcat(*X)])
    b, bs, bn = _binary_info(sm, v_index)
    return ParametricQP(w, p, J, ca.vertcat(*g), ca.vertcat(*lbg), ca.vertcat(*ubg),
                        np.concatenate([np.tile(sm.lbv, N), sm.lbt]),
                        np.concatenate([np.tile(sm.ubv, N), sm.ubt]), b, bs, bn, labels,
                        v_index, states, "condensed", tuple(rows),
                        np.arange(N * nv, N * nv + sm.nt))


def _sides(sm: StageModel, terminal: bool = False) -> list[tuple[list[int], bool, bool]]:
    """Rows grouped by which of their bounds are finite (Opti needs finite sides)."""
    X, V, P = (ca.SX.sym(n, m) for n, m in (("x", sm.nx), ("v", sm.nv), ("p", sm.np_)))
    if terminal:
        g, lbg, ubg, _ = sm.T(X, ca.SX.sym("t", sm.nt), P)
    else:
        _, g, lbg, ubg, _ = sm.F(X, V, P)

    def infinite(e, sign):
        return e.is_constant() and float(ca.evalf(e)) == sign * np.inf

    groups: dict[tuple[bool, bool], list[int]] = {}
    for i in range(g.numel()):
        key = (not infinite(lbg[i], -1), not infinite(ubg[i], 1))
        if key != (False, False):
            groups.setdefault(key, []).append(i)
    return [(idx, lo, hi) for (lo, hi), idx in groups.items()]


def _subject_to(opti: ca.Opti, sides, g, lb, ub, names: list[str]) -> list[str]:
    rows = []
    for idx, lo, hi in sides:
        if lo and hi:
            opti.subject_to(opti.bounded(lb[idx], g[idx], ub[idx]))
        elif hi:
            opti.subject_to(g[idx] <= ub[idx])
        else:
            opti.subject_to(lb[idx] <= g[idx])
        rows += [names[i] for i in idx]
    return rows


def unroll_sparse(sm: StageModel, horizon: int) -> ParametricQP:
    """States kept as decision variables, dynamics as equality rows, built with Opti."""
    N, nx, nv, npar = horizon, sm.nx, sm.nv, sm.np_
    opti = ca.Opti()
    # one parameter and one variable vector, sliced: Opti drops unused blocks otherwise
    nprev = n_previous(sm)
    pall = opti.parameter(nx + (N + 1) * npar + nprev + 1)
    x0 = pall[:nx]
    Ps = [pall[nx + k * npar: nx + (k + 1) * npar] for k in range(N + 1)]
    prev = pall[nx + (N + 1) * npar: nx + (N + 1) * npar + nprev]
    active = pall[-1]
    wall = opti.variable(N * (nv + nx) + sm.nt)
    Vs, Xs = [], [x0]
    sides = _sides(sm)
    labels, lbw, ubw = [], [], []
    v_index = np.zeros((N, nv), int)
    J = 0
    rows = []
    pos = 0
    for k in range(N):
        Vs.append(wall[pos: pos + nv])
        v_index[k] = np.arange(pos, pos + nv)
        pos += nv
        Xs.append(wall[pos: pos + nx])
        pos += nx
        labels += sm.v_labels(k) + sm.x_labels(k + 1)
        lbw += [sm.lbv, sm.lbx]
        ubw += [sm.ubv, sm.ubx]
        xn, gk, lk, uk, lcost = sm.F(Xs[k], Vs[k], Ps[k])
        opti.subject_to(Xs[k + 1] == xn)
        rows += [f"dynamics {lab}" for lab in sm.x_labels(k + 1)]
        rows += _subject_to(opti, sides, gk, lk, uk, [f"{r}@{k}" for r in sm.row_names])
        J += lcost
    Tv = wall[pos: pos + sm.nt]
    t_index = np.arange(pos, pos + sm.nt)
    pos += sm.nt
    labels += sm.t_labels(N)
    lbw.append(sm.lbt)
    ubw.append(sm.ubt)
    gN, lN_, uN, lcostN = sm.T(Xs[N], Tv, Ps[N])
    rows += _subject_to(opti, _sides(sm, terminal=True), gN, lN_, uN,
                        [f"terminal[{i}]" for i in range(gN.numel())])
    J += lcostN + _switching_cost(sm, Vs, prev, active)
    opti.minimize(J)
    if opti.x.numel() != pos:
        raise ModelError("internal: Opti variable layout differs from the expected one")
    states = ca.Function("states", [opti.x, opti.p], [ca.horzcat(*Xs)])
    b, bs, bn = _binary_info(sm, v_index)
    return ParametricQP(opti.x, opti.p, opti.f, opti.g, opti.lbg, opti.ubg,
                        np.concatenate(lbw), np.concatenate(ubw), b, bs, bn, tuple(labels),
                        v_index, states, "sparse", tuple(rows), t_index)


FORMULATIONS = ("condensed", "sparse")


def unroll(sm: StageModel, horizon: int, formulation: str = "condensed") -> ParametricQP:
    """Unroll the stage model over ``horizon`` stages."""
    if formulation == "condensed":
        return unroll_condensed(sm, horizon)
    if formulation == "sparse":
        return unroll_sparse(sm, horizon)
    raise ModelError(f"unknown formulation {formulation!r}; use 'condensed' or 'sparse'")


class Unroll(Reduction):
    """Unroll the stage model over the horizon, condensed or sparse (:func:`unroll`).

    Parameters
    ----------
    horizon : int
        Number of stages N.
    formulation : {"condensed", "sparse"}
        States eliminated (the paper's eq. 8) or kept as variables (CasADi Opti).

    ``invert`` maps a :class:`~toolbox.reductions.chain.MIQPPoint` to named
    trajectories: each state (N + 1, size), each stage decision (N, size), each
    terminal decision (1, size).
    """

    name = "horizon unrolling"

    def __init__(self, horizon: int, formulation: str = "condensed") -> None:
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ModelError(f"horizon must be a positive integer, got {horizon!r}")
        if formulation not in FORMULATIONS:
            raise ModelError(f"unknown formulation {formulation!r}; use 'condensed' or "
                             "'sparse'")
        self.horizon, self.formulation = int(horizon), formulation

    def accepts(self, problem) -> bool:
        return isinstance(problem, StageModel)

    def apply(self, problem: StageModel):
        qp = unroll(problem, self.horizon, self.formulation)
        return qp, Trajectories(problem, qp)

    def invert(self, solution: MIQPPoint, inverse_data: Trajectories) -> dict:
        return inverse_data(solution)


class Trajectories:
    """Named trajectories of the unrolled problem from a decision and a parameter vector.

    The states come from the unrolled problem's ``states`` function ``(w, p) -> X``,
    through a buffered evaluation built at the first call (states are functions of the
    decisions and parameters in the condensed form, decisions in the sparse one).
    """

    def __init__(self, sm: StageModel, qp: ParametricQP) -> None:
        self.qp = qp
        self.v_slices = list(sm.v_slices().items())
        self.x_slices = list(sm.x_slices().items())
        self.t_slices = list(sm.t_slices().items())
        self.shape = (qp.horizon + 1, sm.nx)
        self._eval = None

    def __call__(self, point: MIQPPoint) -> dict[str, np.ndarray]:
        w = np.asarray(point.w, float)
        V = w[self.qp.v_index]
        out: dict[str, np.ndarray] = {}
        for name, sl in self.v_slices:
            out[name] = V[:, sl]
        if point.p is not None:
            X = self.states(w, point.p)
            for name, sl in self.x_slices:
                out[name] = X[:, sl]
        T = w[self.qp.t_index]
        for name, sl in self.t_slices:
            out[name] = T[sl][None, :]
        return out

    def states(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Predicted states (N + 1, nx)."""
        if self._eval is None:
            self._eval = _buffered_states(self.qp)
        _, _, trigger, bw, bp, out = self._eval
        bw[:], bp[:] = w, p
        trigger()
        return out.reshape(self.shape).copy()


def _buffered_states(qp: ParametricQP):
    """``(function, buffer, trigger, w buffer, p buffer, output)`` of the flattened states
    function, evaluated in place through CasADi's buffer interface (no conversion per
    call; the function and its buffer are kept alive with the trigger)."""
    fun = qp.states
    if not isinstance(qp.w, ca.SX):
        fun = fun.expand()
    ws, ps = ca.SX.sym("w", qp.w.numel()), ca.SX.sym("p", qp.p.numel())
    flat = ca.Function("state_trajectory", [ws, ps], [ca.densify(ca.vec(fun(ws, ps)))])
    bw, bp = np.zeros(ws.numel()), np.zeros(ps.numel())
    out = np.zeros(flat.numel_out(0))
    buf, trigger = bind_buffers(flat, (bw, bp), (out,))
    return flat, buf, trigger, bw, bp, out
