"""Receding-horizon hybrid MPC: build the solving chain once, update and solve each step.

The controller holds the chain (:func:`toolbox.reductions.solving_chain`) and calls it:
the numeric MIQP of a parameter vector (``chain.problem``), and the inversion of its
solution back to named trajectories (``chain.invert``).  What is left here is the
controller's own: the parameter vector from named values, and the memory a step carries
to the next.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Mapping, Sequence

import numpy as np

from . import backends
from .backends import evolve
from .errors import DimensionError, ModelError
from .hybrid.cost import Cost
from .hybrid.system import HybridSystem
from .hybrid.variables import Kind
from .miqp import MIQP
from .reductions import (
    HybridOCP,
    MIQPPoint,
    NormEpigraph,
    ParametricMIQP,
    ParametricQP,
    Reduction,
    StageModel,
    report,
    solving_chain,
)
from .reductions.norms import report as norm_report
from .reductions.unroll import n_previous
from .solution import Solution, Status

log = logging.getLogger(__name__)


class HybridMPC:
    """Hybrid MPC of a :class:`HybridSystem` over a horizon, solved as an MIQP each step.

    Parameters
    ----------
    system : HybridSystem
        The declared system.
    cost : Cost
        Stage, terminal and switching terms.
    horizon : int
        Number of stages N.
    formulation : {"condensed", "sparse"}
        States eliminated (paper's eq. 8) or kept as variables (CasADi Opti).
    backend : str
        Default MIQP backend (see :func:`toolbox.backends.available_backends`).
    eliminate : bool
        Apply the product-factor elimination (exact; fewer variables and rows).
    presolve : bool
        Apply MIQP presolve (implied rows dropped, singleton rows to bounds).
    time_limit : float, optional
        Default time limit per solve, s (wall clock: for real-time use).
    node_limit : int, optional
        Default budget per solve in branch-and-bound nodes (or QPs), a count that
        gives the same answer on any machine and load (for simulation; see
        :func:`toolbox.backends.solve`).
    backend_options : mapping, optional
        Extra options passed to the backend.
    reductions : sequence of Reduction, optional
        Further links of the solving chain on the declaration, applied after the
        built-in ones and before the lowering (see
        :func:`toolbox.reductions.solving_chain`).
    compiled : bool or {"presolve", "auto"}
        Build each step's MIQP through compiled code (the data function compiled once
        per machine and cached, the presolve in C; ``"presolve"``: only the presolve;
        ``"auto"``: compiled where a C compiler is found, else the Python path with a
        logged warning); the same MIQPs as the default Python path (see
        :mod:`toolbox.reductions.compiled`).

    Attributes
    ----------
    chain : Chain
        The solving chain, declaration to MIQP; ``chain.problem(p)`` is the numeric MIQP
        at parameter vector ``p``.
    reduced, stage, qp, data
        The chain's problems along the way: the reduced declaration (``HybridOCP``), the
        stage model (``StageModel``), the unrolled problem (``ParametricQP``) and the
        parametric MIQP before presolve (``ParametricMIQP``).
    """

    def __init__(self, system: HybridSystem, cost: Cost, horizon: int, *,
                 formulation: str = "condensed", backend: str = "daqp", eliminate: bool = True,
                 presolve: bool = True, time_limit: float | None = None,
                 node_limit: int | None = None, backend_options: Mapping | None = None,
                 reductions: Sequence[Reduction] = (), compiled: bool | str = False) -> None:
        self.chain = solving_chain(system, cost, horizon, formulation=formulation,
                                   eliminate=eliminate, presolve=presolve, reductions=reductions,
                                   compiled=compiled)
        self.system, self.cost, self.backend = system, cost, backend
        self.time_limit, self.node_limit = time_limit, node_limit
        self.backend_options = dict(backend_options or {})
        self.reduced: HybridOCP = self.chain.output(HybridOCP)
        self.stage: StageModel = self.chain.output(StageModel)
        self.qp: ParametricQP = self.chain.output(ParametricQP)
        self.data: ParametricMIQP = self.chain.output(ParametricMIQP)
        self._numeric = self.chain.problem          # p -> numeric MIQP, every step
        self._prev: np.ndarray | None = None
        self._warm: np.ndarray | None = None
        self._solver_memory = None                  # cbnb's, created on first use
        self._n_previous = n_previous(self.stage)
        self._gathers: dict[tuple, np.ndarray] = {}  # parameter shapes -> gather index
        self.parameter_layout()                     # cached: the per-step path reads it

    @property
    def horizon(self) -> int:
        """Number of stages N."""
        return self.qp.horizon

    @property
    def formulation(self) -> str:
        """``"condensed"`` or ``"sparse"``."""
        return self.qp.formulation

    # ---- inspection ---------------------------------------------------------------------
    @property
    def big_m(self) -> list:
        """Records of every derived big-M row (which bound gave which m and M)."""
        return self.reduced.big_m

    def big_m_report(self) -> str:
        """Printable provenance of every m and M."""
        return report(self.big_m)

    @property
    def norms(self) -> list:
        """Records of every 1-norm and infinity-norm term: which auxiliary variables and
        rows it made, and their bounds (see :class:`toolbox.reductions.NormRecord`)."""
        return self.reduced.norms

    def norm_report(self) -> str:
        """Printable provenance of the norm terms' auxiliary variables, rows and bounds."""
        return norm_report(self.norms)

    def auxiliaries(self, sol: Solution) -> dict[str, np.ndarray]:
        """Values of the norm terms' auxiliary variables in a solution, by name.

        A stage term's variable has shape (N, size), a terminal term's (1, size).  At an
        optimum each 1-norm auxiliary equals ``|Q (e - r)|`` row by row and each
        infinity-norm one ``max_i |Q (e - r)|_i`` (where the cost weighs it).  They are
        not in ``sol.variables``, which holds the declared variables only.
        """
        if not sol.ok or not self.norms:
            return {}
        # the chain's inversion up to the norm link, before it drops the auxiliaries
        named = self.chain.invert(MIQPPoint(sol.x, None), until=NormEpigraph)
        return {rec.variable: named[rec.variable] for rec in self.norms}

    def mld(self, params: Mapping | None = None):
        """The Bemporad-Morari MLD matrices of the reduced system (see :mod:`toolbox.mld`)."""
        from .mld import mld_form

        return mld_form(self.stage, self._stage_params(params, 0))

    # ---- parameters ---------------------------------------------------------------------
    def _stage_params(self, params: Mapping | None, k: int) -> np.ndarray:
        return self._param_matrix(params)[k]

    def _param_matrix(self, params: Mapping | None) -> np.ndarray:
        params = params or {}
        N = self.horizon
        layout = self.parameter_layout()
        if params.keys() != self._param_names:
            unknown = set(params) - {name for name, *_ in layout}
            if unknown:
                raise ModelError(f"unknown parameter(s) {sorted(unknown)}; the system "
                                 f"declares {sorted(n for n, *_ in layout) or 'none'}")
            for name, shape, *_ in layout:
                if name not in params:
                    raise ModelError(f"parameter '{name}' has no value; pass params={{'{name}':"
                                     f" ...}} (shape {shape}, or one per stage)")
        if not layout:
            return np.empty((N + 1, 0))
        values = [params[name] for name, *_ in layout]
        shapes = tuple(v.shape if type(v) is np.ndarray else np.shape(v) for v in values)
        gather = self._gathers.get(shapes)
        if gather is None:
            gather = self._gather_for(shapes)
        raw = np.concatenate([np.asarray(v, dtype=float).reshape(-1) for v in values])
        out = raw[gather]
        if not np.isfinite(out).all():
            raise ModelError("parameters contain NaN or inf; check the measurements feeding "
                             "them")
        self._check_parameter_bounds(out)
        return out

    def _gather_for(self, shapes: tuple) -> np.ndarray:
        """Where each entry of the (N + 1, np) parameter matrix comes from in the
        concatenated, C-order flattened values of shapes ``shapes`` (layout order): the
        arrangement :func:`per_stage` gives, found once per combination of shapes by
        applying it to the values' own indices, so that a step is one gather."""
        N, rows, offset = self.horizon, [], 0
        for (name, shape, _size, _start), vshape in zip(self.parameter_layout(), shapes,
                                                         strict=True):
            count = int(np.prod(vshape, dtype=int))
            index = np.arange(offset, offset + count, dtype=float).reshape(vshape)
            rows.append(np.broadcast_to(per_stage(name, index, shape, N),
                                        (N + 1, shape[0] * shape[1])))
            offset += count
        gather = np.rint(np.hstack(rows)).astype(np.intp)
        if len(self._gathers) >= 16:          # a caller whose shapes keep changing
            self._gathers.clear()
        self._gathers[shapes] = gather
        return gather

    def _check_parameter_bounds(self, P: np.ndarray) -> None:
        """Values outside a parameter's declared bounds would void the big-M constants and
        the norm auxiliaries' bounds derived from them: refuse them."""
        if not hasattr(self, "_param_box"):
            pv = self.stage.p_vars
            lb = np.concatenate([v.lb for v in pv]) if pv else np.zeros(0)
            ub = np.concatenate([v.ub for v in pv]) if pv else np.zeros(0)
            tol = 1e-9 * (1.0 + np.maximum(np.abs(np.where(np.isfinite(lb), lb, 0.0)),
                                           np.abs(np.where(np.isfinite(ub), ub, 0.0))))
            self._param_box = (lb - tol, ub + tol, bool(np.isfinite(lb).any()
                                                        or np.isfinite(ub).any()))
        lo, hi, bounded = self._param_box
        if not bounded or ((P >= lo).all() and (P <= hi).all()):
            return
        bad = np.argwhere((P < lo) | (P > hi))
        if bad.size:
            k, j = (int(i) for i in bad[0])
            name, *_, start = next(row for row in reversed(self.parameter_layout()) if row[3] <= j)
            v = self.stage.p_vars[[r[0] for r in self.parameter_layout()].index(name)]
            raise ModelError(
                f"parameter '{v.label(j - start)}' = {P[k, j]:g} at stage {k} is outside "
                f"its declared bounds [{v.lb[j - start]:g}, {v.ub[j - start]:g}]; the big-M "
                "constants and norm "
                "bounds were derived from them, so widen the bounds where it is declared")

    def _x0_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The declared state bounds with the 1e-9 tolerance of :meth:`solve`'s check
        (the bounds the big-M rows were derived from: fixed once the MPC is built)."""
        box = getattr(self, "_x0_bounds", None)
        if box is None:
            box = self._x0_bounds = (self.stage.lbx - 1e-9, self.stage.ubx + 1e-9)
        return box

    def parameter_layout(self) -> list[tuple[str, tuple[int, int], int, int]]:
        """Where each declared parameter sits in a stage's parameter vector:
        ``(name, shape, size, start)`` in declaration order."""
        if not hasattr(self, "_layout_cache"):
            rows, start = [], 0
            for v in self.stage.p_vars:
                rows.append((v.name, v.shape, v.size, start))
                start += v.size
            self._layout_cache = rows
            self._param_names = frozenset(name for name, *_ in rows)
        return self._layout_cache

    def parameter_vector(self, x0, params: Mapping | None = None,
                         previous: np.ndarray | None = None) -> np.ndarray:
        """The parametric MIQP's parameter vector for initial state ``x0``."""
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.size != self.stage.nx:
            raise DimensionError(f"x0 must have {self.stage.nx} entries "
                                 f"({', '.join(self.stage.x_labels(0))}), got {x0.size}")
        P = self._param_matrix(params)
        nprev = self._n_previous
        prev = np.zeros(nprev) if previous is None else np.asarray(previous, float).reshape(-1)
        if prev.size != nprev:
            order = ", ".join(self.previous_names) or \
                "(none: no switching penalty compares with the previous step)"
            raise DimensionError(
                f"previous must hold {nprev} value(s), the binaries applied at the last "
                f"step in this order: {order}; got {prev.size}")
        vec = np.concatenate([x0, P.reshape(-1), prev[:nprev],
                              (0.0,) if previous is None else (1.0,)])
        if not np.isfinite(vec).all():      # one check for x0 and previous (P is checked)
            if not np.isfinite(x0).all():
                raise ModelError(f"x0 contains NaN or inf: {x0}")
            raise ModelError(f"previous contains NaN or inf: {prev}")
        return vec

    # ---- solving ------------------------------------------------------------------------
    def miqp(self, x0, params: Mapping | None = None, previous=None) -> MIQP:
        """The numeric MIQP for this step (presolved if enabled)."""
        return self._numeric(self.parameter_vector(x0, params, previous))

    def solve(self, x0, params: Mapping | None = None, *, previous=None, warm_start=None,
              backend: str | None = None, time_limit: float | None = None,
              node_limit: int | None = None) -> Solution:
        """Solve the MPC problem from ``x0``; returns a Solution with named trajectories.

        Parameters
        ----------
        x0 : array
            Initial state, in the order of :attr:`state_names`.
        params : mapping, optional
            Values of the declared parameters (one value, or one per stage).
        previous : array, optional
            The binaries applied at the previous control step, for the switching
            penalties declared with ``include_previous=True``: one value each, in the
            order of :attr:`previous_names` (a wrong length is an error).  ``None``
            switches those terms off (a first step).  :meth:`step` passes its memory.
        warm_start : array, optional
            Guess of the MIQP's binaries (order of ``self.qp.binary``); it never changes
            the answer of an exact backend, only how fast it is found.
        backend, time_limit, node_limit : optional
            Override the controller's defaults for this solve.

        ``variables`` holds each state as (N + 1, size) and each decision as (N, size).
        An ``x0`` outside the declared state bounds gives status INFEASIBLE.
        """
        x0 = np.asarray(x0, float).reshape(-1)
        pvec = self.parameter_vector(x0, params, previous)
        lo, hi = self._x0_box()
        if not ((x0 >= lo).all() and (x0 <= hi).all()):     # (x0 is finite: pvec checked)
            bad = np.flatnonzero((x0 < lo) | (x0 > hi))
            lab = self.stage.x_labels(0)[bad[0]]
            return Solution(Status.INFEASIBLE, backend=backend or self.backend,
                            message=f"x0 violates the declared bounds of {lab}; the big-M "
                                    "rows are only valid inside the bounds")
        name = backend or self.backend
        q = self._step_miqp(pvec, name)
        opts = self._options(name)
        sol = backends.solve(q, name,
                             time_limit=time_limit if time_limit is not None else
                             self.time_limit,
                             node_limit=node_limit if node_limit is not None else
                             self.node_limit,
                             warm_start=warm_start, **opts)
        if not sol.ok:
            return sol
        return evolve(sol, variables=self.chain.invert(MIQPPoint(sol.x, pvec)))

    def _step_miqp(self, pvec: np.ndarray, backend: str) -> MIQP:
        """This step's MIQP for ``backend``: on the compiled path, for a backend that
        keeps nothing past its call (``BackendInfo.held_arrays``), the compiled buffers
        themselves (read-only views valid until the next step), else a copy."""
        held = getattr(self._numeric, "held", None)
        if held is not None:
            info = backends.BACKENDS.get(backend.lower()) if isinstance(backend, str) \
                else None
            if info is not None and info.held_arrays:
                return held(pvec)
        return self._numeric(pvec)

    def _options(self, backend: str) -> dict:
        """The backend options of a solve: the controller's, and for ``cbnb`` the solver
        memory this controller carries from step to step (unless one is given)."""
        opts = dict(self.backend_options)
        if backend == "cbnb" and "memory" not in opts:
            if self._solver_memory is None:
                from .backends.cbnb import Memory

                self._solver_memory = Memory()
            opts["memory"] = self._solver_memory
        return opts

    def trajectories(self, w: np.ndarray, pvec: np.ndarray) -> dict[str, np.ndarray]:
        """Named state and decision trajectories from an MIQP solution vector ``w`` at
        parameter vector ``pvec`` (the chain's inversion)."""
        return self.chain.invert(MIQPPoint(w, pvec))

    def incurred_cost(self, x0, params: Mapping | None, sol: Solution,
                      previous: np.ndarray | None = None) -> float:
        """The cost actually incurred at stage 0 when ``sol`` is applied from ``x0``:
        the stage cost at ``x0`` and ``sol``'s stage-0 decisions, plus the switching
        penalty against the binaries applied at the previous step (``previous``, in the
        order of :attr:`memory`; none at the first step).  Summed along a closed loop
        this is the realised cost (not the sum of predicted optima).
        """
        if not sol.ok:
            return float("nan")
        v0 = np.asarray(sol.x, float)[self.qp.v_index[0]]
        p0 = self._param_matrix(params)[0]
        x0 = np.asarray(x0, float).reshape(-1)
        cost = float(self.stage.F(x0, v0, p0)[4])
        if previous is not None:
            used = [(i, w) for i, w, use in self.stage.switching if use]
            for (i, w), before in zip(used, np.asarray(previous, float), strict=True):
                cost += w * (v0[i] - before) ** 2
        return cost

    def first_input(self, sol: Solution) -> np.ndarray:
        """The applied inputs (continuous inputs, then binary inputs) at stage 0."""
        parts = [np.asarray(sol.variables[v.name])[0].reshape(-1)
                 for v in self.system.applied_inputs]
        return np.concatenate(parts) if parts else np.zeros(0)

    def step(self, x0, params: Mapping | None = None, **kw) -> tuple[np.ndarray, Solution]:
        """One receding-horizon step: solve, remember the applied binaries, return u0.

        Returns ``(u0, solution)``; ``u0`` is NaN when the solve found no solution (the
        caller decides on a safe fallback).
        """
        sol = self.solve(x0, params, previous=self._prev, warm_start=self._warm, **kw)
        if not sol.ok:
            log.warning("MPC step: %s (%s)", sol.status.value, sol.message)
            n = sum(v.size for v in self.system.applied_inputs)
            return np.full(n, np.nan), sol
        self._remember(sol)
        return self.first_input(sol), sol

    def _remember(self, sol: Solution) -> None:
        V0 = sol.x[self.qp.v_index[0]]
        self._prev = np.array([V0[i] for i, _, use in self.stage.switching if use])
        modes = sol.x[self.qp.binary].reshape(self.horizon, -1)
        self._warm = np.rint(np.concatenate((modes[1:], modes[-1:]))).reshape(-1)

    def fresh(self) -> HybridMPC:
        """A controller over this one's built solving chain with nothing carried over
        (no previous binaries, warm start or solver memory): what a new ``HybridMPC`` of
        the same arguments would be, without building the chain again (a tenth of a
        second to seconds).  The two share the chain's evaluation buffers, so step them
        one at a time, never from two threads at once."""
        new = copy.copy(self)
        new.backend_options = dict(self.backend_options)
        new._prev, new._warm, new._solver_memory = None, None, None
        return new

    def reset(self) -> None:
        """Forget the previous step (switching reference, warm start, solver memory)."""
        self._prev, self._warm = None, None
        if self._solver_memory is not None:
            self._solver_memory.reset()

    @property
    def memory(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """What a step carries to the next: ``(previous binaries, shifted warm start)``.

        Assignable, so that controllers over the same modes (e.g. a recovery problem
        solved when the main one is infeasible) can hand it to each other.
        """
        return self._prev, self._warm

    @memory.setter
    def memory(self, value: tuple[np.ndarray | None, np.ndarray | None]) -> None:
        self._prev, self._warm = value

    @property
    def previous_names(self) -> list[str]:
        """Labels of the binaries ``previous`` holds (see :meth:`solve`)."""
        labels = self.stage.v_labels(0)
        return [labels[i].rsplit("@", 1)[0] for i, _, use in self.stage.switching if use]

    @property
    def input_names(self) -> list[str]:
        """Labels of the applied input vector."""
        return [v.label(i) for v in self.system.applied_inputs for i in range(v.size)]

    @property
    def state_names(self) -> list[str]:
        """Labels of the state vector."""
        return [v.label(i) for v in self.system.of_kind(Kind.STATE) for i in range(v.size)]


def per_stage(name: str, value, shape: tuple[int, int], N: int) -> np.ndarray:
    """Values of a parameter at stages 0..N as an (N + 1, size) array (column-major).

    A value of the parameter's shape (or any array with that many entries) is used at
    every stage; an array whose leading dimension is N or N + 1 gives one value per stage
    (with N, the last value is repeated for the terminal stage).
    """
    size = shape[0] * shape[1]
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and a.shape[0] == size:          # the common case: a flat vector
        return a[None, :]
    if a.shape == shape or (a.size == size and (a.ndim <= 1 or 1 in shape)):
        flat = a.reshape(-1, order="F") if a.ndim == 2 else a.reshape(-1)
        return flat[None, :]
    for stages in (N + 1, N):
        if a.ndim >= 1 and a.shape[0] == stages and a[0].size == size:
            per = a.reshape(stages, *shape) if a[0].ndim == 2 else a.reshape(stages, -1)
            rows = (per.transpose(0, 2, 1).reshape(stages, size) if per.ndim == 3
                    else per)
            return rows if stages == N + 1 else np.vstack([rows, rows[-1:]])
    raise DimensionError(f"parameter '{name}' must have shape {shape} (same at every stage) "
                         f"or ({N} or {N + 1}, ...) per stage; got {a.shape}")
