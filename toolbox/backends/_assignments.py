"""Admissible binary assignments (mode sequences) of an MIQP, for enumeration.

Binaries are grouped by stage (``miqp.binary_stage``); a binary with stage -1 is a group
of its own.  Within a group every 0/1 pattern is listed and kept if it satisfies each
row of A whose nonzeros are only on that group's binaries (e.g. ``d1 + d2 <= 1``).  The
groups are then combined stage after stage, and each row whose nonzeros are only on
binaries is applied as soon as all the groups it touches are combined, so that the
product never grows with patterns a logic row already excludes.
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import BackendError
from ..miqp import MIQP
from ._qp import within

#: Largest group of binaries enumerated by brute force (2**20 patterns).
MAX_GROUP = 20


def binary_groups(miqp: MIQP) -> list[np.ndarray]:
    """Positions (into ``miqp.binary``) of the binaries of each stage, stages ascending,
    then one group per binary with stage -1."""
    st = miqp.binary_stage
    groups = [np.flatnonzero(st == s) for s in np.unique(st[st >= 0])]
    groups += [np.array([k]) for k in np.flatnonzero(st < 0)]
    return groups


@functools.lru_cache(maxsize=32)
def _all_patterns(k: int) -> np.ndarray:
    bits = (np.arange(2**k)[:, None] >> np.arange(k)[::-1]) & 1
    bits = bits.astype(float)
    bits.flags.writeable = False
    return bits


def _patterns(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """All 0/1 rows within the integer bounds ``lo <= p <= hi`` (shape (count, k))."""
    k = lo.size
    if k > MAX_GROUP:
        raise BackendError(f"enumeration: a stage has {k} binaries (2^{k} patterns); at "
                           f"most {MAX_GROUP} per stage are supported — use backend 'daqp'")
    bits = _all_patterns(k)
    if np.all(lo == 0) and np.all(hi == 1):
        return bits
    return bits[np.all((bits >= lo) & (bits <= hi), axis=1)]


def admissible_assignments(miqp: MIQP, lo: np.ndarray, hi: np.ndarray,
                           max_count: int) -> np.ndarray:
    """Every binary assignment that satisfies the rows involving only binaries.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    lo, hi : numpy.ndarray
        Integer bounds of the binaries (order of ``miqp.binary``).
    max_count : int
        Largest number of assignments allowed at any point of the construction.

    Returns
    -------
    numpy.ndarray
        Shape (count, number of binaries), values 0/1, in the order of ``miqp.binary``.

    Raises
    ------
    BackendError
        When the count would exceed ``max_count``.
    """
    nb = miqp.binary.size
    A = miqp.A
    Ab = A[:, miqp.binary]
    only_bin = ~np.any(A[:, miqp.continuous] != 0.0, axis=1) & np.any(A != 0.0, axis=1)
    logic = np.flatnonzero(only_bin)
    support = Ab[logic] != 0.0                      # (logic rows, binaries)
    applied = np.zeros(logic.size, bool)

    def take_rows(covered: np.ndarray) -> np.ndarray:
        """Logic rows not yet applied whose binaries all lie in ``covered``."""
        inside = ~np.any(support & ~covered, axis=1) & ~applied
        applied[inside] = True
        return logic[inside]

    def satisfied(rows: np.ndarray, cols: np.ndarray, P: np.ndarray) -> np.ndarray:
        if not rows.size:
            return np.ones(P.shape[0], bool)
        return np.all(within(P @ Ab[np.ix_(rows, cols)].T, miqp.lbA[rows], miqp.ubA[rows]),
                      axis=1)

    cols = np.zeros(0, dtype=int)
    covered = np.zeros(nb, bool)
    P = np.zeros((1, 0))
    for g in binary_groups(miqp):
        pats = _patterns(lo[g], hi[g])
        own = np.zeros(nb, bool)
        own[g] = True
        pats = pats[satisfied(take_rows(own), g, pats)]
        count = P.shape[0] * pats.shape[0]
        if count > max_count:
            raise BackendError(
                f"enumeration: {count} admissible binary assignments (and counting) exceed "
                f"max_assignments={max_count}; use backend 'daqp' or raise max_assignments")
        P = np.hstack([np.repeat(P, pats.shape[0], axis=0), np.tile(pats, (P.shape[0], 1))])
        cols = np.concatenate([cols, g])
        covered[g] = True
        rows = take_rows(covered)
        if rows.size:
            P = P[satisfied(rows, cols, P)]
    out = np.empty((P.shape[0], nb))
    out[:, cols] = P
    return out
