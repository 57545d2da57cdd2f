"""The toolbox's stage-wise branch and bound, compiled: backend ``cbnb``.

The tree of :mod:`toolbox.backends.bnb` (one group of binaries per stage, the admissible
patterns of a group as its children: 3 per stage for ``d1 + d2 <= 1``) in C
(``csrc/hmpc_tree.c``, built on first use, :mod:`toolbox.backends.native`), over DAQP's
QP solver with one workspace per solve whose nodes change only bounds, each node
continued from its parent's DAQP state (its working set and LDL factors, kept per depth,
with the branched binaries entered as equalities).  What is proven is what ``bnb``
proves:

* a node is pruned only on a proven lower bound not below the incumbent: from the KKT
  check of its relaxation with DAQP's multipliers (:func:`~toolbox.backends.qp.check_kkt`,
  in C), or before its QP is solved, from its parent's certificate and the curvature
  along the binaries it fixes (``J(y) >= L + 0.5 (y - x)'H(y - x)`` for every feasible
  ``y`` of the parent);
* a node is refuted as infeasible only by a Farkas certificate checked in C (row
  weights from DAQP's direction of infeasibility, or from a least-violation QP), so
  "infeasible" is proved by certificates that cover every branch — except at the root:
  when DAQP finds the root relaxation infeasible and its direction proves nothing, the
  least-violation QP (nf + mr variables: up to 0.2 s at the manipulator's N = 10, 13 s
  at N = 20) is skipped and DAQP's claim is returned as a claim, which the registry
  confirms with HiGHS (``certificate.evidence`` says which);
* the answer is a leaf whose KKT check proves it optimal for its pattern within
  ``GAP_TOL``.

With a controller's ``memory``, the root QP is first solved directly on the last
root's working set (its bounds fix variables, its rows become equalities: an LU
factorization at a vertex, else a Schur complement), without DAQP's set-up, after a
solve whose root relaxation was the answer; the point is taken only when the same KKT
check certifies it and it is integral, else DAQP solves the root as before
(``root_daqp=True`` always does, the reference in the tests).  Once there is an
incumbent, a node QP stops as soon as DAQP's bound (its dual feasible iterate's) reaches
the incumbent's pruning margin, and the node is pruned when the KKT check of that
iterate proves the bound; otherwise it is solved to its end (``cutoff=False`` always).

The relaxation is tighter than ``bnb``'s: the curvature of the binaries moves into the
linear term as far as the Hessian stays positive definite (``x^2 = x`` at 0 and 1, and
``x^2 <= x`` on [0, 1]), so the cost is unchanged at every 0/1 point and every relaxation
is at least as high; on the manipulator's MIQPs the root relaxation is then usually
integral (docs/design.md, "The per-step path").

It needs the continuous part of the Hessian strictly convex (as DAQP's search does); other
MIQPs, and the rare node without a certified answer, are handed to ``bnb``, and the
message says so.  Options: ``tighten`` (default True; False gives ``bnb``'s relaxation),
``fresh`` (default False; True sets DAQP up afresh for every QP, the reference for the
persistent workspace) and ``warm_only`` (default False; True forms every node's working
set again from its parent's, the reference for the resumed nodes: by default a child QP
continues from its parent's DAQP state, the working set and its LDL factors kept per
depth, with only the branched binaries switched, as DAQP's own search does for a dive).
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np

from ..errors import BackendError
from ..miqp import MIQP
from ..solution import Certificate, Solution, Status
from . import native as _native
from ._solution import new_certificate, new_solution
from .common import binary_bounds, make_solution, modes, trivial_infeasibility

NAME = "cbnb"

#: What the search proves (the registry's certificate quotes it).
SEARCH = ("the toolbox's stage-wise branch and bound in C over DAQP QPs, every prune "
          "proven (KKT lower bounds, checked Farkas certificates)")
#: Certificate evidence of an infeasibility proved by the tree itself.
PROVED_INFEASIBLE = "proved infeasible by the compiled tree"

OPTIONS = ("tighten", "fresh", "warm_only", "root_daqp", "cutoff", "memory")


def is_available() -> tuple[bool, str]:
    """Usable when its compiled core can be built here (a C compiler, DAQP's sources)."""
    return _native.status()


def _address(arr: np.ndarray, dtype) -> tuple[np.ndarray, int]:
    """``arr`` as a C-contiguous array of ``dtype`` (no copy when it already is one) and
    the address of its data."""
    if arr.dtype != dtype or not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr, dtype)
    try:        # a third of the time of ``__array_interface__`` (once per array and solve)
        return arr, ctypes.addressof(_BYTE.from_buffer(arr))
    except (TypeError, ValueError):     # read-only or empty arrays
        return arr, arr.__array_interface__["data"][0]


_BYTE = ctypes.c_char


class _Call:
    """The ctypes structures of a solve; reused (by a :class:`Memory`) from one solve to
    the next.  The arrays C reads are kept alive in ``keep`` for the call."""

    def __init__(self) -> None:
        self.problem = _native.Problem()
        self.result = _native.Result()
        self.p_ref = ctypes.addressof(self.problem)
        self.r_ref = ctypes.addressof(self.result)
        self.x = np.zeros(1)
        self.x_ref = self.x.ctypes.data
        self.ints: dict[str, tuple[np.ndarray, np.ndarray, int]] = {}
        self.keep: list = []

    def _int_array(self, name: str, arr: np.ndarray) -> int:
        """The address of ``arr`` as C ints, converted once per array object (the chain
        hands the same ``binary`` and ``binary_stage`` arrays every step)."""
        held = self.ints.get(name)
        if held is not None and held[0] is arr:
            return held[2]
        conv, addr = _address(np.asarray(arr), np.intc)
        self.ints[name] = (arr, conv, addr)
        return addr

    def load(self, miqp: MIQP, warm: np.ndarray | None) -> None:
        n, m = miqp.n, miqp.m
        p, keep = self.problem, []
        p.n, p.m, p.nb, p.c = n, m, miqp.binary.size, float(miqp.c)
        held = miqp.meta.get("held") if miqp.meta else None
        if held is not None and held.owns(miqp):     # the compiled path's own buffers
            (p.H, p.f, p.lbx, p.ubx, p.A, p.lbA, p.ubA, rows) = held.addresses
            p.row_ids = rows if held.arrays[7] is not None else None
            keep.append(held)
        else:
            self._load_arrays(miqp, keep)
        p.binary = self._int_array("binary", miqp.binary)
        p.stage = self._int_array("stage", miqp.binary_stage)
        if warm is not None:
            arr, p.warm = _address(np.asarray(warm), np.float64)
            keep.append(arr)
        else:
            p.warm = None
        if self.x.size < n:
            self.x = np.zeros(n)
            self.x_ref = self.x.ctypes.data
        self.result.x = self.x_ref
        self.keep = keep

    def _load_arrays(self, miqp: MIQP, keep: list) -> None:
        """The MIQP's arrays (converted to C-contiguous doubles where needed) into the
        problem structure; the converted arrays go to ``keep``."""
        p, n, m = self.problem, miqp.n, miqp.m
        for name in ("H", "f", "lbx", "ubx"):
            arr, addr = _address(getattr(miqp, name), np.float64)
            keep.append(arr)
            setattr(p, name, addr)
        for name in ("A", "lbA", "ubA"):
            arr = getattr(miqp, name)
            arr, addr = _address(arr if m else np.zeros(n), np.float64)
            keep.append(arr)
            setattr(p, name, addr)
        rows = miqp.meta.get("rows") if miqp.meta else None
        p.row_ids = self._int_array("rows", rows) if rows is not None and len(rows) == m \
            else None

    def run(self, node_limit: int | None, time_limit: float | None, tighten: bool,
            fresh: bool, memory: int | None, warm_only: bool = False,
            root_daqp: bool = False, cutoff: bool = True) -> _native.Result:
        p = self.problem
        p.node_limit = 0 if node_limit is None else int(node_limit)
        p.time_limit = 0.0 if time_limit is None else float(time_limit)
        p.tighten, p.fresh, p.warm_only = bool(tighten), bool(fresh), bool(warm_only)
        p.root_daqp, p.no_cutoff = bool(root_daqp), not cutoff
        _native.library().hmpc_tree_solve(self.p_ref, self.r_ref, memory)
        self.keep = []
        return self.result


class Memory:
    """What a controller carries from one ``cbnb`` solve to the next: the root
    relaxation's final working set (which warm-starts the next root) and the shift of
    the last tightened relaxation, plus the ctypes structures.  Owned by the caller (e.g.
    :class:`~toolbox.mpc.HybridMPC`), passed as ``memory=``; it never changes an answer,
    only how fast it is found, and :meth:`reset` forgets it."""

    def __init__(self) -> None:
        self._lib = _native.library()
        self._ptr = self._lib.hmpc_tree_memory_new()
        self.call = _Call()

    @property
    def pointer(self) -> int:
        """The C memory (``hmpc_tree_memory *``)."""
        return self._ptr

    def reset(self) -> None:
        """Forget the working set and the shift (the next solve starts cold)."""
        self._lib.hmpc_tree_memory_free(self._ptr)
        self._ptr = self._lib.hmpc_tree_memory_new()

    def __del__(self) -> None:
        ptr, self._ptr = getattr(self, "_ptr", None), None
        if ptr:
            self._lib.hmpc_tree_memory_free(ptr)


def solve(miqp: MIQP, *, time_limit: float | None = None,
          warm_start: np.ndarray | None = None, node_limit: int | None = None,
          tighten: bool = True, fresh: bool = False, warm_only: bool = False,
          root_daqp: bool = False, cutoff: bool = True, memory: Memory | None = None,
          **options) -> Solution:
    """Solve ``miqp`` exactly with the compiled stage-wise branch and bound.

    Parameters
    ----------
    miqp : MIQP
        The problem (H positive semidefinite, its continuous part strictly convex for
        the compiled tree; otherwise ``bnb`` answers).
    time_limit : float, optional
        Wall-clock budget, s, checked before every QP.
    warm_start : numpy.ndarray, optional
        Guess of the binaries (order of ``miqp.binary``): its pattern QP is solved as the
        first incumbent when the root relaxation is not integral.  It never changes the
        answer.
    node_limit : int, optional
        Largest number of QPs (relaxations and leaves), a deterministic budget.
    tighten : bool
        Move the binaries' curvature into the linear term (a tighter relaxation, same
        optimum); False uses ``bnb``'s relaxation.
    fresh : bool
        Set DAQP up afresh (cold) for every QP instead of updating one workspace.
    warm_only : bool
        Form every node's working set again from its parent's final one instead of
        continuing from the parent's DAQP state (the path before the resumed nodes).
    root_daqp : bool
        Solve the root QP with DAQP always.  By default, with a ``memory`` that holds
        the last root's working set, the root QP is first solved directly with that
        working set's constraints as equalities (no DAQP set-up) and taken when the KKT
        check certifies it and its binaries are integral, as DAQP's answer would be;
        anything else goes to DAQP as before.
    cutoff : bool
        Stop a node QP once DAQP's bound reaches the incumbent's (its dual feasible
        iterate, whose bound the KKT check proves, prunes the node); False solves every
        node QP to its end.  The same tree either way.
    memory : Memory, optional
        Carried from the previous solve of a controller (warm start of the root).

    Returns
    -------
    Solution
        ``nodes`` is the number of QPs solved.  An ``optimal`` answer carries the leaf's
        certificate (with the residuals measured in C); an ``infeasible`` one the proof's
        summary.
    """
    if options:
        raise BackendError(f"cbnb: unknown option(s) {sorted(options)}; accepted: "
                           f"{', '.join(OPTIONS)}, time_limit, node_limit, warm_start")
    if node_limit is not None and (isinstance(node_limit, bool) or int(node_limit) < 1):
        raise BackendError(f"cbnb: node_limit must be a positive integer, got {node_limit!r}")
    if memory is not None and not isinstance(memory, Memory):
        raise BackendError(f"cbnb: memory must be a cbnb.Memory, got {type(memory).__name__}")
    call = memory.call if memory is not None else _Call()
    call.load(miqp, warm_start)
    res = call.run(node_limit, time_limit, tighten, fresh,
                   memory.pointer if memory is not None else None, warm_only, root_daqp,
                   cutoff)
    return _answer(miqp, call, res, time_limit, warm_start, node_limit)


def _answer(miqp: MIQP, call: _Call, res, time_limit, warm_start, node_limit) -> Solution:
    st, nodes = res.status, res.nodes
    if st == 0:
        x = call.x[:miqp.n].copy()
        return new_solution(Status.OPTIMAL, res.cost, x, modes(miqp, x), nodes, NAME,
                            f"proved optimal after {nodes} QPs ({_counts(res)})",
                            _leaf_certificate(res))
    if st == 1:
        return _infeasible(miqp, res)
    if st == 2:
        lo, hi = binary_bounds(miqp)
        return make_solution(miqp, Status.INFEASIBLE, backend=NAME,
                             message=trivial_infeasibility(miqp, lo, hi))
    if st in (3, 4):
        what = "node" if st == 3 else "time"
        text = f"{what} limit reached after {nodes} QPs"
        if res.has_point:
            sol = make_solution(miqp, Status.TIME_LIMIT_FEASIBLE, call.x[:miqp.n].copy(),
                                nodes=nodes, backend=NAME, cost=res.cost, message=text)
            return replace(sol, certificate=_leaf_certificate(res))
        return make_solution(miqp, Status.TIME_LIMIT_NO_INCUMBENT, nodes=nodes,
                             backend=NAME, message=text + "; no incumbent")
    why = {-1: "the continuous part of H is not strictly convex",
           -2: f"a node QP had no certified answer after {nodes} QPs",
           -3: "the compiled tree ran out of memory"}.get(st, f"status {st}")
    return _hand_over(miqp, why, nodes, time_limit, warm_start, node_limit)


def _counts(res) -> str:
    return (f"compiled tree; pruned: {res.pruned_parent} on the parent's bound, "
            f"{res.pruned_bound} on their own, {res.pruned_infeasible} infeasible; "
            f"{res.resumed} QPs resumed from the parent's state, {res.cut_off} stopped "
            "at the incumbent's bound"
            + ("; the root from the last working set" if res.predicted else ""))


#: How a leaf's certificate was established (its proven gap is ``leaf_gap``).
LEAF_EVIDENCE = ("pattern QP: the leaf's relaxation, KKT checked in C with DAQP's "
                 "multipliers (the proven gap is leaf_gap); residuals measured in C")


def _leaf_certificate(res) -> Certificate:
    return new_certificate(res.primal, res.integrality, res.leaf_gap, SEARCH, LEAF_EVIDENCE)


def _infeasible(miqp: MIQP, res) -> Solution:
    if res.detail == 1:
        k = int(res.aux)
        text = (f"the rows on the binaries of stage {int(miqp.binary_stage[k])} admit no "
                f"0/1 pattern (binary {miqp.label(int(miqp.binary[k]))})")
    elif res.detail == 2:
        text = f"row {int(res.aux)} holds only fixed variables and is violated"
    elif res.detail == 3:              # DAQP's word only: the registry confirms (HiGHS)
        text = ("DAQP found the root relaxation infeasible; its direction gave no Farkas "
                "certificate (the least-violation QP is skipped at the root)")
        sol = make_solution(miqp, Status.INFEASIBLE, nodes=res.nodes, backend=NAME,
                            message=text)
        return replace(sol, certificate=Certificate(search=SEARCH,
                                                    evidence="claimed, not proved: " + text))
    else:
        text = (f"every branch refuted by a checked Farkas certificate "
                f"({res.pruned_infeasible} of them, {res.nodes} QPs)")
    sol = make_solution(miqp, Status.INFEASIBLE, nodes=res.nodes, backend=NAME,
                        message="no binary pattern has a feasible point: " + text)
    return replace(sol, certificate=Certificate(search=SEARCH,
                                                evidence=f"{PROVED_INFEASIBLE}: {text}"))


def _hand_over(miqp: MIQP, why: str, nodes: int, time_limit, warm_start,
               node_limit) -> Solution:
    """The toolbox's ``bnb`` answers, under this backend's name, saying why."""
    from . import bnb

    sol = bnb.solve(miqp, time_limit=time_limit, warm_start=warm_start,
                    node_limit=node_limit)
    cert = sol.certificate or Certificate()
    return replace(sol, backend=NAME, nodes=sol.nodes + nodes,
                   message=f"{why}; solved by the toolbox's branch and bound (bnb): "
                   f"{sol.message}", certificate=replace(cert, search="handed to bnb: " + why))


__all__ = ["NAME", "is_available", "solve"]
