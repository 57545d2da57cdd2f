"""The per-step MIQP through compiled code: the chain's ``Compile`` link.

``p -> presolve(data(p))`` is the same function as :class:`~.presolve.PresolvedMIQP`'s,
evaluated without Python doing matrix work:

* the data function (:attr:`ParametricMIQP.function <.parametric.ParametricMIQP>`, one
  flat output) generated as C by CasADi and compiled once per problem with the system
  C compiler, cached on disk by the SHA-256 of the function's serialization
  (``$HMPC_CACHE/functions/``), loaded with ``casadi.external`` and evaluated through its
  buffer interface into the same preallocated array;
* the presolve in C (``toolbox/backends/csrc/hmpc_presolve.c``, the same two steps as
  :func:`~.presolve.presolve`, compared with it in tests/test_compiled.py).

The Python functions stay the reference (``HybridMPC(..., compiled=False)``, the
default).  Compiling the data function takes seconds to minutes for large problems (the
manipulator's at N = 5: about 13 s on the loaded 2-core machine), once per machine;
``compile_data=False`` keeps CasADi's virtual machine for it and compiles only the
presolve.

Without a C compiler (or when the build fails) an explicit request (``compiled=True`` or
``"presolve"``) is refused with a :class:`~toolbox.errors.ModelError` that names the fix;
``compiled="auto"`` then keeps the Python path and logs one warning saying why
(docs/design.md, "The per-step path").
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import BackendNotInstalledError, ModelError
from ..miqp import MIQP
from .chain import Reduction
from .parametric import ParametricMIQP
from .presolve import PresolvedMIQP

log = logging.getLogger(__name__)

#: Flags for the generated data functions.  They are long straight-line code, on which
#: gcc's global common-subexpression passes take most of the compile time for little
#: speed (manipulator, N = 5: -O2 78 s and 2.4 us a call, these flags 13 s and 2.3 us,
#: -O0 12 s and 13 us, on the loaded 2-core machine).  ``-ffp-contract=off``: no fused
#: multiply-adds where the target has them (the virtual machine's rounding, on any CPU).
FUNCTION_FLAGS = ("-O2", "-fno-gcse", "-fno-tree-pre", "-fno-schedule-insns2",
                  "-ffp-contract=off", "-fPIC", "-shared")


def compiled_function(fn: ca.Function) -> ca.Function:
    """``fn`` as compiled C (``casadi.external``), built once and cached on disk.

    Raises
    ------
    ModelError
        Without a C compiler, or when the build fails (with the compiler's output).
    """
    from ..backends.native import cache_root, compiler

    cc = compiler()
    if cc is None:
        raise ModelError("compiled=True needs a C compiler (gcc) on PATH to compile the "
                         "MIQP data function; install it or pass compiled=False")
    digest = hashlib.sha256((fn.serialize() + repr(FUNCTION_FLAGS) + Path(cc).name)
                            .encode()).hexdigest()[:20]
    target = cache_root() / "functions" / digest / f"{fn.name()}.so"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            src = Path(tmp) / f"{fn.name()}.c"
            cwd = os.getcwd()
            try:
                os.chdir(tmp)
                fn.generate(src.name, {"with_header": False})
            finally:
                os.chdir(cwd)
            out = Path(tmp) / target.name
            run = subprocess.run([cc, *FUNCTION_FLAGS, str(src), "-o", str(out), "-lm"],
                                 capture_output=True, text=True)
            if run.returncode != 0:
                raise ModelError(f"compiling the MIQP data function failed:\n"
                                 f"{(run.stdout + run.stderr)[-2000:]}")
            os.replace(out, target)
    return ca.external(fn.name(), str(target))


def compiled_or_interpreted(fn: ca.Function) -> ca.Function:
    """``fn`` compiled (:func:`compiled_function`) where a C compiler is found, else
    ``fn`` itself (CasADi's virtual machine), with one log line saying why.

    For evaluators whose numbers must not depend on the path: the generated C performs
    the virtual machine's floating-point operations in its order (no contraction into
    fused multiply-adds, ``-ffp-contract=off``), so both give the same bits (checked for
    the audit in tests/test_fast_audit.py, the capsule distances in
    tests/test_geometry.py, the robot snapshot in tests/test_robots.py and the human
    velocities in tests/test_human_compiled.py)."""
    from ..backends.native import compiler

    if compiler() is None:
        _say_once(f"no C compiler: {fn.name()} runs on CasADi's virtual machine (slower, "
                  "the same numbers)")
        return fn
    try:
        return compiled_function(fn)
    except ModelError as err:
        _say_once(f"{fn.name()} runs on CasADi's virtual machine: {err}")
        return fn


_SAID: set[str] = set()


def _say_once(text: str) -> None:
    if text not in _SAID:
        _SAID.add(text)
        log.info(text)


class CompiledMIQP:
    """``p -> presolve(data(p))`` (or ``data(p)``) through compiled code.

    Parameters
    ----------
    data : ParametricMIQP
        The chain's parametric MIQP (its CasADi function is compiled, or evaluated by
        CasADi's virtual machine when ``compile_data`` is False).
    presolve : bool
        Presolve every MIQP (in C).
    compile_data : bool
        Compile the data function (cached on disk).
    """

    def __init__(self, data: ParametricMIQP, presolve: bool = True,
                 compile_data: bool = True) -> None:
        from ..backends import native as _native

        self.data = data
        self.n, self.n_p = data.n, data.n_p
        self.do_presolve = bool(presolve)
        try:
            self._lib = _native.library()
        except BackendNotInstalledError as err:
            raise ModelError(f"the compiled MIQP path needs the toolbox's C library: {err}; "
                             "pass compiled=False (or 'auto' to fall back)") from err
        if compile_data:
            data.use_function(compiled_function(data.flat_function))
        n, m, qp = data.n, data.m, data.qp
        rows = max(m, 1)
        is_bin = np.zeros(n, np.intc)
        is_bin[np.asarray(qp.binary, int)] = 1
        self._lbw = np.ascontiguousarray(qp.lbw, float)
        self._ubw = np.ascontiguousarray(qp.ubw, float)
        self.H, self.f, self.c = np.zeros((n, n)), np.zeros(n), np.zeros(1)
        self.lbx, self.ubx = np.zeros(n), np.zeros(n)
        self.keep = np.zeros(rows, np.intc)
        self.A = np.zeros((rows, n))
        self.lbA, self.ubA = np.zeros(rows), np.zeros(rows)
        scratch = (np.zeros((rows, n)), np.zeros(rows), np.zeros(rows))
        self._held = (is_bin, scratch)
        args = _native.MIQPArgs(n=n, m=m, do_presolve=int(self.do_presolve))
        for name, arr in (("flat", data.out_buffer), ("lbw", self._lbw), ("ubw", self._ubw),
                          ("is_binary", is_bin), ("H", self.H), ("f", self.f), ("c", self.c),
                          ("A_full", scratch[0]), ("lbA_full", scratch[1]),
                          ("ubA_full", scratch[2]), ("lbx", self.lbx), ("ubx", self.ubx),
                          ("keep", self.keep), ("A", self.A), ("lbA", self.lbA),
                          ("ubA", self.ubA)):
            setattr(args, name, arr.ctypes.data)
        self._args = args
        self._args_ref = ctypes.addressof(args)
        self._meta = {"row_names": qp.row_names, "formulation": qp.formulation}
        self._views: dict[int, tuple] = {}      # k -> read-only views of k rows (held)

    def _run(self, pvec: np.ndarray) -> int:
        """Evaluate the data and presolve into the held buffers; the number of rows."""
        self.data.evaluate(pvec)
        return self._lib.hmpc_miqp_data_args(self._args_ref)

    def __call__(self, pvec: np.ndarray) -> MIQP:
        """The (presolved) numeric MIQP at parameter vector ``pvec``: the same as
        ``presolve(data(pvec))`` (:class:`~.presolve.PresolvedMIQP`)."""
        k = self._run(pvec)
        qp = self.data.qp
        meta = dict(self._meta)
        if self.do_presolve:
            meta["rows"] = self.keep[:k].astype(int)
        return MIQP.trusted(H=self.H.copy(), f=self.f.copy(), c=float(self.c[0]),
                            A=self.A[:k].copy(), lbA=self.lbA[:k].copy(),
                            ubA=self.ubA[:k].copy(), lbx=self.lbx.copy(), ubx=self.ubx.copy(),
                            binary=qp.binary, binary_stage=qp.binary_stage,
                            binary_names=qp.binary_names, labels=qp.labels, meta=meta)

    def held(self, pvec: np.ndarray) -> MIQP:
        """The same MIQP as :meth:`__call__`, whose arrays are read-only views of the held
        buffers instead of copies: valid until the next evaluation, for a backend that
        keeps nothing past its call (``meta["held"]``, :mod:`toolbox.backends.held`,
        names their addresses; the kept rows are C ints)."""
        k = self._run(pvec)
        views = self._views.get(k)
        if views is None:
            views = self._views[k] = self._held_views(k)
        qp = self.data.qp
        meta = dict(self._meta)
        if self.do_presolve:
            meta["rows"] = views[7]
        meta["held"] = views[8]
        return MIQP.trusted(H=views[0], f=views[1], c=float(self.c[0]), A=views[4],
                            lbA=views[5], ubA=views[6], lbx=views[2], ubx=views[3],
                            binary=qp.binary, binary_stage=qp.binary_stage,
                            binary_names=qp.binary_names, labels=qp.labels, meta=meta)

    def _held_views(self, k: int) -> tuple:
        from ..backends.held import FIELDS, HeldArrays

        bufs = [getattr(self, name) for name in FIELDS]    # H, f, lbx, ubx, A, lbA, ubA
        views = [b.view() for b in bufs[:4]] + [b[:k] for b in bufs[4:]]
        views.append(self.keep[:k] if self.do_presolve else None)
        for v in views:
            if v is not None:
                v.flags.writeable = False
        addresses = tuple(b.ctypes.data for b in bufs) + (self.keep.ctypes.data,)
        return (*views, HeldArrays(tuple(views), addresses))


class Compile(Reduction):
    """The per-step MIQP through compiled code (:class:`CompiledMIQP`): the last link of
    a chain built with ``compiled=True``, ``"presolve"`` or ``"auto"``.

    Parameters
    ----------
    compile_data : bool
        Compile the data function too (not only the presolve).
    fallback : bool
        When the compiled code cannot be built (no C compiler, a failed build), keep the
        Python path and log a warning instead of raising.
    """

    name = "compile"

    def __init__(self, compile_data: bool = True, fallback: bool = False) -> None:
        self.compile_data = compile_data
        self.fallback = fallback

    def accepts(self, problem) -> bool:
        return isinstance(problem, (ParametricMIQP, PresolvedMIQP))

    def apply(self, problem):
        data, pre = (problem.data, True) if isinstance(problem, PresolvedMIQP) \
            else (problem, False)
        try:
            return CompiledMIQP(data, pre, self.compile_data), None
        except ModelError as err:
            if not self.fallback:
                raise
            log.warning("compiled='auto': %s; the per-step MIQP stays on the Python path",
                        err)
            return problem, None
