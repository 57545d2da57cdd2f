"""The admissible assignments arranged as a tree over stages, and the QPs at its nodes.

A node at depth ``d`` fixes the binaries of the first ``d`` groups (stages) to one of
the admissible prefixes; its leaves are the admissible assignments with that prefix.
Sorting the assignments lexicographically by group makes every node a contiguous range
of rows, so the tree needs no explicit links.

:class:`NodeQP` solves, on one DAQP workspace (set up once, only bounds change), the
*relaxation* of a node — fixed binaries at their values, the others relaxed to [0, 1] —
whose optimum is a valid lower bound on every leaf below it.  (Leaves, every binary
fixed, are solved on the smaller continuous QP, :class:`~toolbox.backends._qp.
FixedBinaryQP`.)

The Hessian gets ``eps/2 (x^2 - x)`` on each binary, non-positive on [0, 1], so the
relaxation bound stays valid.  Remaining singular directions are left to DAQP's
proximal iterations, which are exact for a QP without binary constraints.
"""

from __future__ import annotations

import daqp
import numpy as np

from ..miqp import MIQP
from . import _qp
from ._assignments import TreeLayout

#: Curvature added on binaries, relative to the largest diagonal entry of H.
BINARY_EPS = 1e-6


class StageTree:
    """Admissible assignments sorted by group, with the row range of every node.

    Parameters
    ----------
    B : numpy.ndarray
        Admissible assignments, shape (count, binaries), order of ``miqp.binary``.
    groups : list of numpy.ndarray
        Positions of the binaries of each group, in branching order.
    lower : numpy.ndarray
        A valid lower bound per assignment (``-inf`` if none).
    layout : TreeLayout, optional
        The sorting of ``B`` by ``groups``, if already known (cached).
    """

    def __init__(self, B: np.ndarray, groups: list[np.ndarray], lower: np.ndarray,
                 layout: TreeLayout | None = None) -> None:
        # The sorting and the node ranges depend on B and the groups only (``layout``,
        # cached with the assignments); the bounds of the nodes come from ``lower``.
        lay = TreeLayout(B, groups) if layout is None else layout
        self.groups, self.depth, self.prefix_cols = lay.groups, lay.depth, lay.prefix_cols
        self.B, self.lower = lay.B, lower[lay.order]
        count = self.B.shape[0]
        # starts[d]: first row of every node of depth d (depth 0: the root).
        self.starts: list[np.ndarray] = lay.starts
        self.min_lower: list[np.ndarray] = [np.array([self.lower.min(initial=np.inf)])]
        for d in range(1, self.depth + 1):
            st = self.starts[d]
            self.min_lower.append(np.minimum.reduceat(self.lower, st) if count else st * 0.0)

    def children(self, depth: int, start: int, end: int) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """Row ranges ``[s, e)`` of the children of node ``[start, end)`` at ``depth``,
        and their smallest leaf lower bound, sorted by that bound."""
        st = self.starts[depth + 1]
        i0, i1 = np.searchsorted(st, [start, end])
        s = st[i0:i1]
        e = np.append(s[1:], end)
        lb = self.min_lower[depth + 1][i0:i1]
        k = np.argsort(lb, kind="stable")
        return s[k], e[k], lb[k]


class NodeQP:
    """Relaxation QPs of the nodes of the stage tree, on one DAQP workspace.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    lo, hi : numpy.ndarray
        Integer bounds of the binaries (order of ``miqp.binary``).
    settings : dict, optional
        DAQP settings.
    """

    def __init__(self, miqp: MIQP, lo: np.ndarray, hi: np.ndarray,
                 settings: dict | None = None) -> None:
        self.miqp = miqp
        H, f = miqp.H.copy(), miqp.f.copy()
        b = miqp.binary
        eps = BINARY_EPS * max(1.0, float(np.abs(np.diag(H)).max(initial=0.0)))
        H[b, b] += eps
        f[b] -= 0.5 * eps
        self.H, self.f = H, f
        keep = ~_qp.zero_rows(miqp)
        A = np.ascontiguousarray(miqp.A[keep])
        lbA, ubA = miqp.lbA[keep], miqp.ubA[keep]
        lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
        lbx[b], ubx[b] = lo, hi
        sense = np.zeros(miqp.n + A.shape[0], dtype=np.intc)
        sense[: miqp.n][lbx == ubx] = _qp.SENSE_EQUALITY
        sense[miqp.n:][lbA == ubA] = _qp.SENSE_EQUALITY
        self._bu0 = _qp.to_daqp_bounds(np.concatenate([ubx, ubA]))
        self._bl0 = _qp.to_daqp_bounds(np.concatenate([lbx, lbA]))
        self._bu, self._bl = self._bu0.copy(), self._bl0.copy()
        self._settings = dict(settings or {})
        self._data = (np.ascontiguousarray(H), f, A, sense)
        self._setup()
        self.solved = 0

    def _setup(self) -> None:
        """(Re)build the DAQP workspace (also after a failure, to drop its state)."""
        H, f, A, sense = self._data
        self.model = daqp.Model()
        if self._settings:
            self.model.settings = self._settings
        self._flag, _ = self.model.setup(H, f.copy(), A, self._bu0.copy(), self._bl0.copy(),
                                         sense.copy())

    def _solve(self, positions: np.ndarray, values: np.ndarray) -> tuple[int, np.ndarray]:
        idx = self.miqp.binary[positions]
        self._bu[:] = self._bu0
        self._bl[:] = self._bl0
        self._bu[idx] = values
        self._bl[idx] = values
        self.model.update(bupper=self._bu, blower=self._bl)
        x, _, exitflag, _ = self.model.solve()
        self.solved += 1
        return exitflag, x

    def relaxation(self, positions: np.ndarray, values: np.ndarray) -> float:
        """Lower bound on every assignment with these binaries fixed (``+inf`` if the
        relaxation is infeasible, ``-inf`` if DAQP fails)."""
        if self._flag < 0:
            return -np.inf
        exitflag, x = self._solve(positions, values)
        if exitflag == _qp.EXIT_INFEASIBLE:
            return np.inf
        if exitflag != _qp.EXIT_OPTIMAL:
            if exitflag < 0:
                self._setup()              # drop the failed working set
            return -np.inf                 # no bound: the subtree is explored
        return float(0.5 * x @ self.H @ x + self.f @ x + self.miqp.c)
