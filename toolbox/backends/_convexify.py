"""A strictly convex Hessian with the same costs at integer points, for DAQP.

* On a binary, ``eps/2 (x^2 - x)`` is zero at 0 and 1: adding it changes no integer
  point's cost, and it is non-positive on [0, 1] (relaxations stay lower bounds).
* On continuous directions with no curvature (e.g. ``z = d*f`` columns), a proximal term
  ``eps_j/2 (x_j - m_j)^2`` centred in the box, with ``eps_j = eps * scale / width_j^2``,
  raises any feasible point's cost by at most ``sum eps_j width_j^2 / 8`` (the *bias*).

The regularised Hessian and the shift of the gradient depend on H, the branched
binaries, the bounds and the two weights, not on ``f``: they are cached for the last
few distinct inputs (compared byte for byte), so that a controller whose Hessian does not
change between steps computes them once.  When H does change, the check that it is
strictly convex usually needs no factorisation: a bound from a recent Hessian settles it
(:func:`_strictly_convex`, with the factorisation's decision).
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


def _positive_definite(M: np.ndarray) -> bool:
    """True when the Cholesky factorisation of ``M`` succeeds."""
    try:
        np.linalg.cholesky(M)
        return True
    except np.linalg.LinAlgError:
        return False


#: Last few results: (key, data the slow path also read or None, H, shift of f, bias).
_CACHE: list[tuple[tuple, tuple | None, np.ndarray, np.ndarray, float]] = []
_CACHE_SIZE = 4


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
        Regularised cost ``0.5 x'Hx + f'x``.  ``H`` may be shared with later calls
        (it is cached): do not modify it.
    bias : float
        Upper bound on how much the continuous regularisation can raise the cost of any
        feasible point (``inf`` if a regularised column is unbounded); 0 when only
        binaries needed curvature.
    """
    H0 = miqp.H
    free = np.asarray(free)
    key = (H0.shape, H0.dtype.str, free.dtype.str, H0.tobytes(), free.tobytes(),
           float(binary_eps), float(continuous_eps))
    for k, extra, H, shift, bias in tuple(_CACHE):
        if k == key and (extra is None or extra == _slow_key(miqp)):
            return H, miqp.f + shift, bias
    H, shift, bias, slow = _regularise(miqp, free, binary_eps, continuous_eps)
    _CACHE.insert(0, (key, _slow_key(miqp) if slow else None, H, shift, bias))
    del _CACHE[_CACHE_SIZE:]
    return H, miqp.f + shift, bias


def _slow_key(miqp: MIQP) -> tuple:
    """What the regularisation of continuous columns reads besides H and ``free``."""
    return (miqp.binary.dtype.str, miqp.lbx.dtype.str, miqp.ubx.dtype.str,
            miqp.binary.tobytes(), miqp.lbx.tobytes(), miqp.ubx.tobytes())


class _Reference:
    """A recent regularised Hessian and its smallest eigenvalue, to prove that a nearby
    one is strictly convex without factorising it (Weyl's inequality).

    ``hits`` counts the shortcuts it gave; a reference that gave none is replaced only
    after ``backoff`` further failures (doubling), so that Hessians too far apart or
    too close to singular do not pay for an eigenvalue computation at every call.
    """

    __slots__ = ("key", "H", "low", "hits", "backoff", "waited")

    def __init__(self, key: tuple, H: np.ndarray, backoff: int = 1) -> None:
        self.key, self.H, self.low = key, H.copy(), float(np.linalg.eigvalsh(H)[0])
        self.hits, self.backoff, self.waited = 0, backoff, 0


_REFERENCE: list[_Reference | None] = [None]


def _strictly_convex(H: np.ndarray, scale: float, key: tuple) -> bool:
    """Whether ``numpy.linalg.cholesky(H - CURVATURE_TOL * scale * I)`` succeeds.

    Shortcut: with ``R`` a recent Hessian (same shape and branched binaries) whose
    smallest eigenvalue is ``low``, the smallest eigenvalue of ``H`` (the symmetric
    matrix of its lower triangle, which Cholesky and ``eigvalsh`` read) is at least
    ``low - sqrt(2) ||H - R||_F``.  When that exceeds the threshold by a margin of
    ``1e-6 n scale``, far above rounding, the factorisation is certain to succeed and
    is skipped.  Otherwise it is done, and on success ``H`` may become the reference.
    """
    n = H.shape[0]
    threshold = CURVATURE_TOL * scale
    ref = _REFERENCE[0]
    if ref is not None and ref.key == key:
        D = H - ref.H
        if ref.low - np.sqrt(2.0 * float(np.vdot(D, D))) >= threshold + 1e-6 * n * scale:
            ref.hits += 1
            return True
    T = H.copy()
    T.flat[:: n + 1] -= threshold
    if not _positive_definite(T):
        return False
    if n == 0:
        return True
    if ref is None or ref.key != key or ref.hits:
        _REFERENCE[0] = _Reference(key, H)
    else:                                  # the last reference gave no shortcut
        ref.waited += 1
        if ref.waited >= ref.backoff:
            _REFERENCE[0] = _Reference(key, H, min(2 * ref.backoff, 1024))
    return True


def _regularise(miqp: MIQP, free: np.ndarray, binary_eps: float,
                continuous_eps: float) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """The regularised Hessian, the shift added to ``f``, the bias (see
    :func:`convexify`) and whether continuous columns had to be regularised."""
    n = miqp.n
    H = np.array(miqp.H, float)
    shift = np.zeros(n)
    d = H.diagonal()
    scale = max(1.0, float(np.abs(d).max())) if n else 1.0
    eps_b = binary_eps * scale
    H.reshape(-1)[free * (n + 1)] += eps_b          # H[free, free] += eps_b
    shift[free] = -0.5 * eps_b
    if _strictly_convex(H, scale, (n, free.tobytes())):   # the common case
        return H, shift, 0.0, False
    w, V = np.linalg.eigh(H)
    flat = w < CURVATURE_TOL * scale
    if not np.any(flat):
        return H, shift, 0.0, False
    weight = np.sum(V[:, flat] ** 2, axis=1)
    cont = np.zeros(n, bool)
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
        shift[j] -= eps * centre
    if np.linalg.eigvalsh(H).min() < CURVATURE_TOL * scale:
        # Curvature still missing in directions mixing many columns: use every column.
        rest = np.setdiff1d(miqp.continuous, cols)
        H[rest, rest] += continuous_eps * scale
        bias = np.inf if rest.size else bias
    return H, shift, bias, True
