"""A strictly convex Hessian with the same costs at integer points, for DAQP.

* On a binary, ``eps/2 (x^2 - x)`` is zero at 0 and 1: adding it changes no integer
  point's cost, and it is non-positive on [0, 1] (relaxations stay lower bounds).
* On continuous directions with no curvature (e.g. ``z = d*f`` columns), a proximal term
  ``eps_j/2 (x_j - m_j)^2`` centred in the box, with ``eps_j = eps * scale / width_j^2``,
  raises any feasible point's cost by at most ``sum eps_j width_j^2 / 8`` (the *bias*).
"""

from __future__ import annotations

import numpy as np

from ..miqp import MIQP

#: Curvature added on binaries, relative to the largest diagonal entry of H.
BINARY_EPS = 1e-6
#: Proximal weight on continuous zero-curvature columns, relative, times 1/width^2.
CONTINUOUS_EPS = 1e-7
#: Eigenvalues below this (relative) count as zero curvature.
CURVATURE_TOL = 1e-9


def convexify(miqp: MIQP, free: np.ndarray, binary_eps: float = BINARY_EPS,
              continuous_eps: float = CONTINUOUS_EPS) -> tuple[np.ndarray, np.ndarray, float]:
    """A strictly convex Hessian and gradient with the same integer-point costs.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    free : numpy.ndarray of int
        Indices (into the variables) of the binaries that are branched on.
    binary_eps, continuous_eps : float
        Relative curvature added on binaries, and on continuous zero-curvature columns
        (times ``1 / width^2``).

    Returns
    -------
    H, f : numpy.ndarray
        Regularised cost ``0.5 x'Hx + f'x``.
    bias : float
        Upper bound on how much the continuous regularisation can raise the cost of any
        feasible point (``inf`` if a regularised column is unbounded); 0 when only
        binaries needed curvature.
    """
    H, f = miqp.H.copy(), miqp.f.copy()
    scale = max(1.0, float(np.abs(np.diag(H)).max(initial=0.0)))
    eps_b = binary_eps * scale
    H[free, free] += eps_b
    f[free] -= 0.5 * eps_b
    try:                                  # fast path: already strictly convex
        np.linalg.cholesky(H - CURVATURE_TOL * scale * np.eye(miqp.n))
        return H, f, 0.0
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(H)
    flat = w < CURVATURE_TOL * scale
    if not np.any(flat):
        return H, f, 0.0
    weight = np.sum(V[:, flat] ** 2, axis=1)
    cont = np.zeros(miqp.n, bool)
    cont[miqp.continuous] = True
    cols = np.flatnonzero(cont & (weight > 1e-8))
    if cols.size == 0:
        cols = miqp.continuous
    bias = 0.0
    for j in cols:
        lb, ub = float(miqp.lbx[j]), float(miqp.ubx[j])
        eps = continuous_eps * scale
        if lb == ub:                      # a fixed column: the term is the constant 0
            centre = lb
        elif np.isfinite(lb) and np.isfinite(ub):
            width, centre = ub - lb, 0.5 * (lb + ub)
            eps /= max(width**2, 1e-6)
            bias += eps * width**2 / 8.0
        else:                             # half-open or free: no bound on the bias
            centre = lb if np.isfinite(lb) else (ub if np.isfinite(ub) else 0.0)
            bias = np.inf
        H[j, j] += eps
        f[j] -= eps * centre
    if np.linalg.eigvalsh(H).min() < CURVATURE_TOL * scale:
        # Curvature still missing in directions mixing many columns: use every column.
        rest = np.setdiff1d(miqp.continuous, cols)
        H[rest, rest] += continuous_eps * scale
        bias = np.inf if rest.size else bias
    return H, f, bias
