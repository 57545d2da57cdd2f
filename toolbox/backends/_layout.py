"""An MIQP's constraints in DAQP's layout, cached per structure.

DAQP takes simple bounds then rows, ``blower <= (x, A x) <= bupper`` with a ``sense``
flag per constraint (equality, binary).  Building them costs a few dozen small numpy
operations, while a controller's MIQPs keep most of them from one step to the next (the
bounds of the variables, the pattern of zero rows of A, often the row bounds).
:func:`daqp_layout` therefore caches them, keyed by the bytes of the arrays they are
computed from (so any change of a value, in place or not, is a different key):

* from ``binary``, ``lbx``, ``ubx`` and ``binary_stage``: the integer bounds of the
  binaries, the branched ones, the simple bounds with binaries at their integer bounds,
  and the layout of :meth:`MIQP.modes`;
* from ``lbA``, ``ubA`` and the mask of the rows of A with a nonzero coefficient (DAQP
  cannot normalise the others; the mask is computed at every call): the bounds of the
  rows handed to DAQP.

A itself is not cached: its nonzero rows are taken at every call (no copy when none is
zero).  Every cached array is shared by later calls with the same data: read it, never
write to it (``daqp.solve`` leaves its inputs untouched).
"""

from __future__ import annotations

import numpy as np

from ..miqp import MIQP
from . import _qp

#: Entries kept per cache (a controller alternates between a few problems at most).
CACHE_SIZE = 4


def _lookup(cache: list, key: tuple):
    for k, value in tuple(cache):          # a snapshot: safe if another thread inserts
        if k == key:
            return value
    return None


def _store(cache: list, key: tuple, value) -> None:
    cache.insert(0, (key, value))
    del cache[CACHE_SIZE:]


def _clip(values: np.ndarray) -> np.ndarray:
    """:func:`_qp.to_daqp_bounds` in place."""
    np.minimum(values, _qp.DAQP_INF, out=values)
    np.maximum(values, -_qp.DAQP_INF, out=values)
    return values


def _widened(bl: np.ndarray, bu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``bl``/``bu`` widened by :data:`_qp.FEAS_TOL` exactly as in :func:`_qp.within`."""
    tol = _qp.FEAS_TOL
    lo = np.abs(bl)
    lo += 1.0
    lo *= tol
    hi = np.abs(bu)
    hi += 1.0
    hi *= tol
    return np.subtract(bl, lo, out=lo), np.add(bu, hi, out=hi)


class _Simple:
    """The simple-bound half of a :class:`DaqpLayout`; ``empty``: a lower bound above its
    upper bound; ``modes``: the layout of :meth:`MIQP.modes` (None: one row)."""

    __slots__ = ("lo", "hi", "free", "bu", "bl", "sense", "empty", "modes")

    def __init__(self, miqp: MIQP) -> None:
        b = miqp.binary
        self.lo, self.hi = _qp.binary_bounds(miqp)   # raises NotBinaryError
        bu, bl = np.array(miqp.ubx, float), np.array(miqp.lbx, float)
        bu[b], bl[b] = self.hi, self.lo
        self.free = b[self.lo < self.hi]
        self.sense = np.zeros(bu.size, dtype=np.intc)
        self.sense[bl == bu] = _qp.SENSE_EQUALITY
        self.sense[self.free] = _qp.SENSE_BINARY
        self.empty = bool((bl > bu).any())           # before clipping
        self.bu, self.bl = _clip(bu), _clip(bl)
        self.modes = _qp.mode_layout(np.asarray(miqp.binary_stage))


class _Rows:
    """The row half of a :class:`DaqpLayout` (rows with a nonzero coefficient)."""

    __slots__ = ("bu", "bl", "sense", "suspect")

    def __init__(self, miqp: MIQP, keep: np.ndarray | None) -> None:
        lbA, ubA = miqp.lbA, miqp.ubA
        self.suspect = bool((lbA > ubA).any())
        if keep is None:
            bu, bl = np.array(ubA, float), np.array(lbA, float)
        else:
            zero = ~keep
            self.suspect = self.suspect or bool(
                (zero & ((lbA > _qp.FEAS_TOL) | (ubA < -_qp.FEAS_TOL))).any())
            bu, bl = np.array(ubA[keep], float), np.array(lbA[keep], float)
        self.sense = (bl == bu).astype(np.intc)
        self.sense *= _qp.SENSE_EQUALITY
        self.bu, self.bl = _clip(bu), _clip(bl)


class DaqpLayout:
    """The constraints of an MIQP as DAQP takes them, but for A (see the module
    docstring).

    Attributes
    ----------
    lo, hi : numpy.ndarray
        Integer bounds of the binaries (:func:`_qp.binary_bounds`).
    free : numpy.ndarray
        Indices (into the variables) of the binaries that are not fixed.
    bu, bl : numpy.ndarray
        Upper and lower bounds of the simple bounds (binaries at ``lo``/``hi``) then of
        the rows of A with a nonzero coefficient, clipped to ``±1e30``.
    sense : numpy.ndarray
        DAQP's flags: equality where the bounds are equal, binary on ``free``.
    suspect : bool
        True when :func:`_qp.trivial_infeasibility` may find a reason (an empty box or
        row interval, a zero row whose bounds exclude 0): ask it.
    keep : numpy.ndarray or None
        Mask of the rows of A with a nonzero coefficient (``None``: all of them).
    modes : tuple or None
        Layout of :meth:`MIQP.modes` (:func:`_qp.mode_layout`).
    """

    __slots__ = ("lo", "hi", "free", "bu", "bl", "sense", "suspect", "keep", "modes",
                 "_lo_tol", "_hi_tol")

    def __init__(self, simple: _Simple, rows: _Rows, keep: np.ndarray | None) -> None:
        self.lo, self.hi, self.free, self.modes = simple.lo, simple.hi, simple.free, \
            simple.modes
        self.bu = np.concatenate((simple.bu, rows.bu))
        self.bl = np.concatenate((simple.bl, rows.bl))
        self.sense = np.concatenate((simple.sense, rows.sense))
        self.suspect = simple.empty or rows.suspect
        self.keep = keep
        self._lo_tol = self._hi_tol = None

    @property
    def zero(self) -> np.ndarray | None:
        """Mask of the rows of A with no nonzero coefficient (``None``: no such row)."""
        return None if self.keep is None else ~self.keep

    def feasible(self, x: np.ndarray, A: np.ndarray) -> bool:
        """:func:`_qp.feasible` for a point whose binaries are exactly 0/1 within their
        integer bounds, ``A`` being the rows kept: the simple bounds and those rows
        within tolerance (zero rows hold when ``suspect`` is False; NaN and ``±inf``
        fail)."""
        if self._lo_tol is None:
            self._lo_tol, self._hi_tol = _widened(self.bl, self.bu)
        z = np.concatenate((x, A @ x)) if A.shape[0] else x
        return bool((z >= self._lo_tol).all() and (z <= self._hi_tol).all())

    def modes_of(self, xb: np.ndarray) -> np.ndarray:
        """:meth:`MIQP.modes` from the binaries ``xb`` (already 0/1)."""
        if self.modes is None:
            return xb.astype(int).reshape(1, -1)
        keep, rows, cols, shape = self.modes
        out = np.zeros(shape, int)
        out[rows, cols] = xb[keep]
        return out


_SIMPLE: list = []
_ROWS: list = []
_BOTH: list = []


def daqp_layout(miqp: MIQP) -> tuple[DaqpLayout, np.ndarray]:
    """The :class:`DaqpLayout` of ``miqp`` (from the cache when its data was seen) and
    the rows of A with a nonzero coefficient, C-contiguous.

    Raises :class:`~toolbox.errors.NotBinaryError` (from :func:`_qp.binary_bounds`) for a
    binary whose bounds are not within [0, 1].
    """
    b, lbx, ubx, st = miqp.binary, miqp.lbx, miqp.ubx, np.asarray(miqp.binary_stage)
    A, lbA, ubA = miqp.A, miqp.lbA, miqp.ubA
    keep = A.any(axis=1)
    if keep.all():
        keep, rows_of_A = None, np.ascontiguousarray(A)
    else:
        rows_of_A = np.ascontiguousarray(A[keep])
    key = ((b.dtype.str, lbx.dtype.str, ubx.dtype.str, st.dtype.str, b.tobytes(),
            lbx.tobytes(), ubx.tobytes(), st.tobytes()),
           (lbA.dtype.str, ubA.dtype.str, lbA.tobytes(), ubA.tobytes(),
            None if keep is None else keep.tobytes()))
    layout = _lookup(_BOTH, key)
    if layout is not None:
        return layout, rows_of_A
    simple = _lookup(_SIMPLE, key[0])
    if simple is None:
        simple = _Simple(miqp)
        _store(_SIMPLE, key[0], simple)
    rows = _lookup(_ROWS, key[1])
    if rows is None:
        rows = _Rows(miqp, keep)
        _store(_ROWS, key[1], rows)
    layout = DaqpLayout(simple, rows, keep)
    _store(_BOTH, key, layout)
    return layout, rows_of_A
