"""MIQP-level presolve links that keep the optimum and shrink the problem.

* :func:`singleton_rows_to_bounds`: a row with one nonzero is a bound; it tightens the
  variable's box (rounded inward for binaries) and leaves the rows.
* :func:`drop_implied_rows`: a row whose range over the box already lies within its
  bounds can never be active; it is dropped (an empty row with ``lb <= 0 <= ub`` too).

Neither changes the variables, so inversion is the identity.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..miqp import MIQP


def row_range(miqp: MIQP) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest value of every row over the simple bounds (may be infinite)."""
    A = miqp.A
    pos, neg = np.maximum(A, 0.0), np.minimum(A, 0.0)
    with np.errstate(invalid="ignore"):
        lo = _dot_inf(pos, miqp.lbx) + _dot_inf(neg, miqp.ubx)
        hi = _dot_inf(pos, miqp.ubx) + _dot_inf(neg, miqp.lbx)
    return lo, hi


def _dot_inf(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M @ v`` where zero coefficients times infinite bounds count as 0."""
    finite = np.isfinite(v)
    out = M[:, finite] @ v[finite]
    inf_part = M[:, ~finite] * v[~finite]  # only nonzero coefficients yield +-inf
    inf_part = np.where(M[:, ~finite] == 0, 0.0, inf_part)
    return out + inf_part.sum(axis=1)


def singleton_rows_to_bounds(miqp: MIQP) -> MIQP:
    """Move rows with a single nonzero coefficient into the variable bounds."""
    nnz = (miqp.A != 0).sum(axis=1)
    single = np.flatnonzero(nnz == 1)
    if single.size == 0:
        return miqp
    lbx, ubx = miqp.lbx.copy(), miqp.ubx.copy()
    isbin = np.zeros(miqp.n, bool)
    isbin[miqp.binary] = True
    for r in single:
        j = int(np.flatnonzero(miqp.A[r])[0])
        a = miqp.A[r, j]
        lo, hi = miqp.lbA[r] / a, miqp.ubA[r] / a
        if a < 0:
            lo, hi = hi, lo
        if isbin[j]:
            lo, hi = np.ceil(lo - 1e-9), np.floor(hi + 1e-9)
        lbx[j], ubx[j] = max(lbx[j], lo), min(ubx[j], hi)
    keep = np.setdiff1d(np.arange(miqp.m), single)
    return _keep_rows(replace(miqp, lbx=lbx, ubx=ubx), keep)


def drop_implied_rows(miqp: MIQP, tol: float = 1e-9) -> MIQP:
    """Drop rows that the simple bounds already imply."""
    lo, hi = row_range(miqp)
    scale = 1.0 + np.abs(miqp.A).max(axis=1, initial=0.0)
    implied = (lo >= miqp.lbA - tol * scale) & (hi <= miqp.ubA + tol * scale)
    if not implied.any():
        return miqp
    return _keep_rows(miqp, np.flatnonzero(~implied))


def _keep_rows(miqp: MIQP, keep: np.ndarray) -> MIQP:
    meta = dict(miqp.meta)
    names = meta.get("row_names")
    if names is not None and len(names) == miqp.m:
        meta["row_names"] = tuple(names[i] for i in keep)
    return replace(miqp, A=miqp.A[keep], lbA=miqp.lbA[keep], ubA=miqp.ubA[keep], meta=meta)


def presolve(miqp: MIQP) -> MIQP:
    """All MIQP-level presolve links in order."""
    return drop_implied_rows(singleton_rows_to_bounds(miqp))
