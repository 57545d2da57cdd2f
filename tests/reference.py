"""An independent reference for MIQPs: enumerate every binary point, solve each QP.

Exact for the small problems of the tests (2^10 points at most).  Each fixed-binary QP is
solved by DAQP with proximal regularisation (exact for semidefinite Hessians; no
branching is involved, so the branch-and-bound caveat of eps_prox does not apply).
"""

from __future__ import annotations

import itertools

import daqp
import numpy as np

from toolbox.miqp import MIQP


def brute_force(q: MIQP) -> tuple[float, np.ndarray | None]:
    """Optimal cost and point (``inf``, None when infeasible)."""
    best, best_x = np.inf, None
    for bits in itertools.product((0.0, 1.0), repeat=q.binary.size):
        lb, ub = q.lbx.copy(), q.ubx.copy()
        lb[q.binary], ub[q.binary] = np.maximum(lb[q.binary], bits), np.minimum(ub[q.binary],
                                                                                bits)
        if np.any(lb > ub):
            continue
        bu = np.minimum(np.concatenate([ub, q.ubA]), 1e30)
        bl = np.maximum(np.concatenate([lb, q.lbA]), -1e30)
        sense = np.zeros(bu.size, dtype=np.int32)
        sense[np.flatnonzero(bu == bl)] = 5
        x, _, exitflag, _ = daqp.solve(q.H, q.f, q.A, bu, bl, sense, eps_prox=1e-4,
                                       iter_limit=100000)
        if exitflag == 1 and q.violation(x) < 1e-6:
            c = q.objective(x)
            if c < best:
                best, best_x = c, x
    return best, best_x
