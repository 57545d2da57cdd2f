"""Bonmin backend: CasADi's ``nlpsol('bonmin')`` with the ``discrete`` option, run in a
worker process so that a crash of the native solver cannot take the interpreter down.

Only the B-BB algorithm (NLP-based branch and bound, Ipopt at every node) is used:
B-QG and B-Hyb were measured to report success on answers up to 37 % above the optimum.
Bonmin is general but slow (hundreds of ms per manipulator step): a reference, not the
real-time backend.

**Isolation.**  Bonmin 1.8 in the CasADi 3.8 wheel can die with a segmentation fault:
on BM99's sparse MIQP from x0 = (-6, -4), N = 3, an internal Bonmin error is raised
during branching and ``CbcModel::~CbcModel`` crashes while the exception unwinds
(gdb: ``CbcModel::resetModel`` <- ``~CbcModel`` <- ``BonminInterface::solve [.cold]``).
The trigger is Ipopt's default treatment of fixed variables; with
``fixed_variable_treatment = make_constraint`` the same problem solves.  So the solves
run in a child process (:class:`_Worker`, started once and reused), the variants of
:data:`VARIANTS` are tried in turn (a crash or a Bonmin error moves on to the next, in a
fresh child), and a crash of every variant is a ``SOLVER_ERROR`` with the signal in the
message.  The child's C-level output goes to ``/dev/null``.
"""

from __future__ import annotations

import atexit
import os
import pickle
import re
import select
import struct
import subprocess
import sys
import threading

import numpy as np

from ..errors import BackendError
from ..miqp import MIQP
from ..solution import Solution, Status
from .common import Deadline, binary_bounds, make_solution, trivial_infeasibility

NAME = "bonmin"
#: Bonmin options always set (others can be passed as ``**options``).
DEFAULT_OPTIONS = {
    "algorithm": "B-BB",
    "print_level": 0, "bb_log_level": 0, "nlp_log_level": 0, "fp_log_level": 0,
    "lp_log_level": 0, "milp_log_level": 0, "oa_log_level": 0, "sb": "yes",
    # Prune only nodes that cannot improve by more than this (default 1e-5 misses
    # optima closer than that).
    "cutoff_decr": 1e-9,
    "allowable_gap": 0.0, "allowable_fraction_gap": 0.0,
}
#: Tried in turn: ``make_constraint`` first (it avoids the crash described above), then
#: Ipopt's default and ``relax_bounds`` (each variant has failed on some problem that
#: another solved).
VARIANTS = ({"fixed_variable_treatment": "make_constraint"}, {},
            {"fixed_variable_treatment": "relax_bounds"})
#: Seconds the parent waits beyond the time limit before it kills a silent child.
GRACE_S = 30.0
_NLP_LINE = re.compile(r"^NLP0014I", re.MULTILINE)


def is_available() -> tuple[bool, str]:
    """Whether CasADi was built with its bonmin plugin."""
    import casadi as ca

    if not ca.has_nlpsol("bonmin"):
        return False, "this CasADi build has no bonmin plugin"
    return True, f"casadi {ca.__version__} with bonmin (in a worker process)"


# ------------------------------------------------------------------- the child's side
def solve_here(miqp: MIQP, options: dict, x0: np.ndarray) -> dict:
    """One Bonmin B-BB solve in this process (the worker calls it).

    Returns a dict with ``return_status``, ``x``, ``nodes`` or ``error`` (Bonmin's
    exception text).
    """
    import contextlib
    import io

    import casadi as ca

    x = ca.SX.sym("x", miqp.n)
    obj = 0.5 * ca.mtimes([x.T, ca.DM(miqp.H), x]) + ca.mtimes(ca.DM(miqp.f).T, x) + miqp.c
    g = ca.mtimes(ca.DM(miqp.A), x) if miqp.m else ca.SX(0, 1)
    lo, hi = binary_bounds(miqp)
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    lbx[miqp.binary], ubx[miqp.binary] = lo, hi
    discrete = np.zeros(miqp.n, bool)
    discrete[miqp.binary] = True
    log = io.StringIO()
    with contextlib.redirect_stdout(log):
        try:
            solver = ca.nlpsol("miqp_bonmin", "bonmin", {"x": x, "f": obj, "g": g},
                               {"discrete": discrete.tolist(), "print_time": False,
                                "bonmin": options})
        except RuntimeError as exc:
            return {"refused": str(exc).strip()[-300:]}
        try:
            out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=miqp.lbA, ubg=miqp.ubA)
        except RuntimeError as exc:
            return {"error": str(exc).strip()[-300:]}
    return {"return_status": str(solver.stats().get("return_status", "Unknown")),
            "x": np.asarray(out["x"], float).reshape(-1),
            "nodes": len(_NLP_LINE.findall(log.getvalue()))}


def _serve() -> None:
    """The worker's loop: requests and replies are length-prefixed pickles on the
    original stdin/stdout; everything else the child writes goes to /dev/null."""
    inp = os.fdopen(os.dup(0), "rb")
    out = os.fdopen(os.dup(1), "wb")
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return
        miqp, options, x0 = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        reply = pickle.dumps(solve_here(miqp, options, x0))
        out.write(struct.pack("<Q", len(reply)) + reply)
        out.flush()


# ------------------------------------------------------------------ the parent's side
class _Worker:
    """A child Python process running :func:`_serve`, started when first needed."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        self.lock = threading.Lock()

    def _start(self) -> subprocess.Popen:
        if self.proc is None or self.proc.poll() is not None:
            env = dict(os.environ)
            env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
            self.proc = subprocess.Popen(
                [sys.executable, "-c", "from toolbox.backends.bonmin import _serve; _serve()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                env=env)
        return self.proc

    def stop(self) -> None:
        """Stop the child (if running) and close its pipes."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for pipe in (self.proc.stdin, self.proc.stdout):
                if pipe is not None:
                    pipe.close()
        self.proc = None

    def call(self, miqp: MIQP, options: dict, x0: np.ndarray,
             timeout: float | None) -> dict:
        """The child's reply, or ``{"crash": text}`` when it died or hung."""
        with self.lock:
            proc = self._start()
            data = pickle.dumps((miqp, options, x0))
            try:
                proc.stdin.write(struct.pack("<Q", len(data)) + data)
                proc.stdin.flush()
                head = self._read(proc, 8, timeout)
                body = self._read(proc, struct.unpack("<Q", head)[0], timeout)
                return pickle.loads(body)
            except (BrokenPipeError, EOFError, TimeoutError) as exc:
                try:
                    code = proc.wait(timeout=0 if isinstance(exc, TimeoutError) else 10)
                except subprocess.TimeoutExpired:
                    code = None
                self.stop()
                if isinstance(exc, TimeoutError):
                    return {"crash": f"no answer within {timeout:.0f} s; the worker was "
                                     "stopped"}
                return {"crash": f"the bonmin worker died ({_signal_text(code)})"}

    @staticmethod
    def _read(proc: subprocess.Popen, size: int, timeout: float | None) -> bytes:
        buf = b""
        fd = proc.stdout.fileno()
        while len(buf) < size:
            ready, _, _ = select.select([fd], [], [], timeout)
            if not ready:
                raise TimeoutError
            chunk = os.read(fd, size - len(buf))
            if not chunk:
                raise EOFError
            buf += chunk
        return buf


def _signal_text(code: int | None) -> str:
    if code is None:
        return "no exit code"
    if code < 0:
        import signal

        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


_WORKER = _Worker()
atexit.register(_WORKER.stop)   # no child left running (and no ResourceWarning) at exit


def solve(miqp: MIQP, *, time_limit: float | None = None,
          warm_start: np.ndarray | None = None, **options) -> Solution:
    """Solve ``miqp`` with Bonmin's B-BB in the worker process.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    time_limit : float, optional
        Wall-clock budget, s (``bonmin.time_limit``; CasADi's setup is not counted by
        Bonmin, the worker's start-up is).
    warm_start : numpy.ndarray, optional
        Guess of the binaries: Ipopt starts from the binaries at this guess (the
        continuous variables at 0, within their bounds).
    **options
        Bonmin/Ipopt options, e.g. ``node_limit``, ``tol``.  ``algorithm`` other than
        ``"B-BB"`` is refused.

    Returns
    -------
    Solution
        ``nodes`` is the number of NLP relaxations Bonmin solved (counted from its log).
    """
    algo = str(options.get("algorithm", "B-BB"))
    if algo.upper() != "B-BB":
        raise BackendError(f"bonmin backend: algorithm {algo!r} is refused — B-QG and "
                           "B-Hyb returned answers up to 37 % above the optimum; use B-BB")
    deadline = Deadline(time_limit)
    lo, hi = binary_bounds(miqp)
    why = trivial_infeasibility(miqp, lo, hi)
    if why:
        return make_solution(miqp, Status.INFEASIBLE, backend=NAME, message=why)
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    lbx[miqp.binary], ubx[miqp.binary] = lo, hi
    x0 = np.clip(np.zeros(miqp.n), lbx, ubx)
    if warm_start is not None:
        x0[miqp.binary] = np.clip(np.rint(warm_start), lo, hi)
    failures = []
    for extra in VARIANTS:
        bon = {**DEFAULT_OPTIONS, **options, **extra, "algorithm": "B-BB"}
        if time_limit is not None:
            bon["time_limit"] = max(deadline.remaining(), 1e-3)
        wait = None if time_limit is None else deadline.remaining() + GRACE_S
        reply = _WORKER.call(miqp, bon, x0, wait)
        if "refused" in reply:
            raise BackendError(f"bonmin backend: CasADi refused the options {options}: "
                               f"{reply['refused']}")
        if "return_status" in reply:
            return _answer(miqp, reply, failures)
        failures.append(reply.get("crash") or f"Bonmin error: {reply['error']}")
        if deadline.expired():
            break
    return make_solution(miqp, Status.SOLVER_ERROR, backend=NAME,
                         message=f"bonmin failed ({len(failures)} attempts): "
                         + "; ".join(failures))


def _answer(miqp: MIQP, reply: dict, failures: list[str]) -> Solution:
    ret, x, nodes = reply["return_status"], reply["x"], reply["nodes"]
    note = f" (after {len(failures)} failed attempts: {'; '.join(failures)})" \
        if failures else ""
    if ret == "SUCCESS":
        x = x.copy()
        x[miqp.binary] = np.rint(x[miqp.binary])
        return make_solution(miqp, Status.OPTIMAL, x, nodes=nodes, backend=NAME,
                             message="bonmin B-BB: SUCCESS" + note)
    if ret == "INFEASIBLE":
        return make_solution(miqp, Status.INFEASIBLE, nodes=nodes, backend=NAME,
                             message="bonmin B-BB: INFEASIBLE" + note)
    if ret == "LIMIT_EXCEEDED":
        x = x.copy()
        x[miqp.binary] = np.rint(x[miqp.binary])
        from .common import feasible

        ok = feasible(miqp, x)
        return make_solution(miqp, Status.TIME_LIMIT_FEASIBLE if ok else
                             Status.TIME_LIMIT_NO_INCUMBENT, x if ok else None, nodes=nodes,
                             backend=NAME, message="bonmin B-BB: LIMIT_EXCEEDED (time or "
                             "node limit)" + note)
    hint = "; give the continuous variables finite bounds" \
        if ret == "CONTINUOUS_UNBOUNDED" else ""
    return make_solution(miqp, Status.SOLVER_ERROR, nodes=nodes, backend=NAME,
                         message=f"bonmin B-BB: {ret}{hint}{note}")
