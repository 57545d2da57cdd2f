"""Load a built export as a Python controller (ctypes on ``lib<name>.so``)."""

from __future__ import annotations

import ctypes
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..mpc import per_stage
from ..solution import Solution, Status
from .errors import ExportError
from .folder import load_built

_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)


class ExportedController:
    """The compiled step with the call of :meth:`toolbox.mpc.HybridMPC.step`.

    ``step(x0, params)`` returns ``(u0, modes, cost)``: ``modes`` is (N, binaries per
    stage), ``u0`` NaN and ``cost`` NaN when the step found no solution (``status`` holds
    the C return code).  Like the Python controller it remembers the applied switching
    binaries for the next step; :meth:`reset` forgets them.  Not thread-safe (the C step
    uses static buffers).
    """

    def __init__(self, out_dir: str | Path) -> None:
        out = Path(out_dir)
        meta, self._lib = load_built(out, "toolbox.export.generate")
        self.meta = meta
        self.name = meta["name"]
        self._step = getattr(self._lib, f"{self.name}_step")
        self._step.argtypes = [_D, _D, _D, _I, _D]
        self._step.restype = ctypes.c_int
        self._solution = getattr(self._lib, f"{self.name}_solution")
        self._solution.argtypes = [_D]
        self._nodes = getattr(self._lib, f"{self.name}_nodes")
        self._nodes.restype = ctypes.c_int
        self.tree = meta.get("tree", "daqp")
        self._tree_used = getattr(self._lib, f"{self.name}_tree_used", None)
        if self._tree_used is not None:
            self._tree_used.restype = ctypes.c_int
        self._set_tighten = getattr(self._lib, f"{self.name}_set_tighten", None)
        self.nx, self.n_params = meta["nx"], meta["n_params"]
        self.nu, self.nb, self.horizon = meta["nu"], meta["nb"], meta["horizon"]
        self._x0 = np.zeros(self.nx)
        self._par = np.zeros(max(self.n_params, 1))
        self._u = np.zeros(max(self.nu, 1))
        self._modes = np.zeros(max(self.nb, 1), dtype=np.intc)
        self._cost = np.zeros(1)
        self._w = np.zeros(meta["n"])
        # the buffers' C pointers, formed once (each data_as costs microseconds a call)
        self._ptrs = (self._x0.ctypes.data_as(_D), self._par.ctypes.data_as(_D),
                      self._u.ctypes.data_as(_D), self._modes.ctypes.data_as(_I),
                      self._cost.ctypes.data_as(_D))
        self._w_ptr = self._w.ctypes.data_as(_D)
        self._prev: np.ndarray | None = None
        self.status = 0

    def raw_step(self, x0, params_vector) -> tuple[np.ndarray, np.ndarray, float]:
        """One C step with the parameter vector after x0 given explicitly."""
        self._x0[:] = np.asarray(x0, float).reshape(-1)
        if self.n_params:
            self._par[:] = np.asarray(params_vector, float).reshape(-1)
        self.status = self._step(*self._ptrs)
        modes = self._modes[:self.nb].reshape(self.horizon, -1).copy()
        return self._u[:self.nu].copy(), modes, float(self._cost[0])

    def nodes(self) -> int:
        """Branch-and-bound nodes of the last step."""
        return int(self._nodes())

    def tree_used(self) -> str | None:
        """Which tree answered the last step: ``"hmpc"`` (the toolbox's), ``"daqp"``
        (DAQP's: the export's tree, or the toolbox's handed over), or None (no tree
        ran: x0 outside its bounds; or an export older than generator 5)."""
        if self._tree_used is None:
            return None
        return {0: "hmpc", 1: "daqp"}.get(int(self._tree_used()))

    def set_tighten(self, on: bool) -> None:
        """The relaxation of the toolbox's tree (``tree="hmpc"`` exports): True, the
        default, is backend cbnb's tightened one; False is bnb's (more nodes, the same
        answers).

        Raises
        ------
        ExportError
            For an export that runs DAQP's tree (or one older than generator 5).
        """
        if self._set_tighten is None or self._set_tighten(ctypes.c_int(int(on))) != 0:
            raise ExportError(f"{self.name}: the exported step runs DAQP's branch and "
                              "bound; tighten applies to the toolbox's tree (tree='hmpc')")

    def params_vector(self, params: Mapping | None = None) -> np.ndarray:
        """The parameter vector after x0 (stage parameters, previous binaries, flag)."""
        params = params or {}
        N = self.horizon
        P = np.zeros((N + 1, self.meta["n_stage_params"]))
        for name, shape, size, start in self.meta["layout"]:
            if name not in params:
                raise ExportError(f"parameter '{name}' has no value")
            P[:, start:start + size] = per_stage(name, params[name], tuple(shape), N)
        nprev = len(self.meta["previous_index"])
        prev = np.zeros(nprev) if self._prev is None else self._prev
        on = 0.0 if self._prev is None else 1.0
        return np.concatenate([P.reshape(-1), prev, [on]])

    def step(self, x0, params: Mapping | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """One receding-horizon step: ``(u0, modes, cost)``; remembers the switching."""
        out = self.raw_step(x0, self.params_vector(params))
        if self.status == 0:
            self._solution(self._w_ptr)
            self._prev = self._w[self.meta["previous_index"]].copy()
        return out

    def reset(self) -> None:
        """Forget the previous step."""
        self._prev = None


def load(out_dir: str | Path) -> ExportedController:
    """The built controller in ``out_dir`` (see :class:`ExportedController`)."""
    return ExportedController(out_dir)


class ExportedMPC:
    """A :class:`~toolbox.mpc.HybridMPC` whose MIQP is solved by its built C export.

    The same ``step(x0, params) -> (u0, Solution)``, ``memory`` and ``reset`` as the
    Python controller, so code written against ``HybridMPC.step`` (a receding-horizon
    controller with its fallbacks) runs on the C library unchanged.  The parameter
    vector is assembled by the Python ``mpc`` (``parameter_vector``) and the named
    trajectories of the returned :class:`~toolbox.solution.Solution` are computed from
    the C solution vector by ``mpc.trajectories``; the solve is the C step alone.
    ``solve_time_s`` is the wall time of the C call (ctypes included).  Time limits
    and warm starts are accepted and ignored (the C step has neither).

    Raises
    ------
    ExportError
        When the export in ``out_dir`` was not generated from this controller's problem
        (its data function hash differs).
    """

    def __init__(self, mpc, out_dir: str | Path) -> None:
        from .generate import problem_hash

        self.mpc = mpc
        self.lib = ExportedController(out_dir)
        if self.lib.meta.get("data_hash") != problem_hash(mpc):
            raise ExportError(f"{out_dir} holds the export of another controller; "
                              "regenerate it from this one (toolbox.export.generate)")
        self._prev: np.ndarray | None = None
        self._warm = None

    def step(self, x0, params: Mapping | None = None, **_ignored):
        """One step on the C library: ``(u0, Solution)`` (u0 NaN without a solution)."""
        pvec = self.mpc.parameter_vector(x0, params, self._prev)
        nx = self.lib.nx
        t0 = time.perf_counter()
        u, modes, cost = self.lib.raw_step(pvec[:nx], pvec[nx:])
        dt = time.perf_counter() - t0
        st = self.lib.status
        if st != 0:
            status = Status.INFEASIBLE if st == 1 else Status.SOLVER_ERROR
            return np.full(u.size, np.nan), Solution(
                status, solve_time_s=dt, backend="c-export",
                message=f"C step returned {st}")
        self.lib._solution(self.lib._w_ptr)
        w = self.lib._w.copy()
        sol = Solution(Status.OPTIMAL, cost=cost, x=w, modes=modes,
                       variables=self.mpc.trajectories(w, pvec), solve_time_s=dt,
                       nodes=self.lib.nodes(),
                       backend="c-export")
        self._prev = w[self.lib.meta["previous_index"]].copy()
        return u, sol

    @property
    def memory(self):
        """``(previous binaries, warm start)`` as :attr:`HybridMPC.memory`."""
        return self._prev, self._warm

    @memory.setter
    def memory(self, value) -> None:
        self._prev, self._warm = value

    def reset(self) -> None:
        """Forget the previous step."""
        self._prev, self._warm = None, None

    def __getattr__(self, name):
        return getattr(self.mpc, name)

