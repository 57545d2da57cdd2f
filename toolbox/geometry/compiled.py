"""Pairwise capsule distances as a generated CasADi function (the control loop's hot path).

The same quantities as :func:`toolbox.geometry.pairwise_capsule_distance`, for fixed
numbers of capsules on each side, computed by Ericson's clamped closest-point algorithm
(Real-Time Collision Detection, 5.1.9) written in SX with ``if_else``, every field of
:class:`CapsuleDistance` from one generated function of a pair mapped over the pairs,
compiled where gcc is found (about a second per pair of sizes, cached on disk) and
evaluated through a preallocated buffer: under 20 us a call for YuMi's 4 x 9 pairs (the
virtual machine with the closest points formed in numpy took 65 us), instead of a
fraction of a millisecond for the general vectorised numpy version.  The numpy version
stays the reference (tests compare both, parallel and crossing segments included).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..buffers import bind_buffers
from ..reductions.compiled import compiled_or_interpreted
from .capsules import CapsuleDistance

_EPS = 1e-14


def _clamp01(x):
    return ca.fmin(ca.fmax(x, 0.0), 1.0)


def _segment_pair(a0, a1, b0, b1):
    """(s, t) of the closest points of two segments (SX 3-vectors)."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e = ca.dot(d1, d1), ca.dot(d2, d2)
    f, c, b = ca.dot(d2, r), ca.dot(d1, r), ca.dot(d1, d2)
    safe_a = ca.if_else(a > _EPS, a, 1.0)
    safe_e = ca.if_else(e > _EPS, e, 1.0)
    denom = a * e - b * b
    s_gen = ca.if_else(denom > _EPS * a * e, _clamp01((b * f - c * e) /
                                                       ca.if_else(denom > 0, denom, 1.0)), 0.0)
    t_gen = (b * s_gen + f) / safe_e
    s_lo, s_hi = _clamp01(-c / safe_a), _clamp01((b - c) / safe_a)
    s_gen2 = ca.if_else(t_gen < 0, s_lo, ca.if_else(t_gen > 1, s_hi, s_gen))
    t_gen2 = _clamp01(t_gen)
    # degenerate segments
    s = ca.if_else(a <= _EPS, 0.0, ca.if_else(e <= _EPS, s_lo, s_gen2))
    t = ca.if_else(a <= _EPS, ca.if_else(e <= _EPS, 0.0, _clamp01(f / safe_e)),
                   ca.if_else(e <= _EPS, 0.0, t_gen2))
    return s, t


def _normal(pa, pb, a0, a1, b0, b1):
    v = pb - pa
    nv = ca.norm_2(v)
    cr = ca.cross(a1 - a0, b1 - b0)
    ncr = ca.norm_2(cr)
    centres = 0.5 * (b0 + b1 - a0 - a1)
    cr_n = cr / ca.if_else(ncr > 0, ncr, 1.0)
    cr_n = ca.if_else(ca.dot(cr_n, centres) < 0, -cr_n, cr_n)
    nc = ca.norm_2(centres)
    fallback = ca.if_else(ncr > 1e-12, cr_n,
                          ca.if_else(nc > 1e-12, centres / ca.if_else(nc > 0, nc, 1.0),
                                     ca.DM([0.0, 0.0, 1.0])))
    return ca.if_else(nv > 1e-12, v / ca.if_else(nv > 0, nv, 1.0), fallback)


#: The fields of :class:`CapsuleDistance`, in its order, and their sizes per pair.
_FIELDS = (("distance", 1), ("p_a", 3), ("p_b", 3), ("normal", 3), ("axis_a", 3),
           ("axis_b", 3), ("s", 1), ("t", 1))


class PairwiseCapsuleDistance:
    """Callable ``(A0, A1, RA, B0, B1, RB) -> CapsuleDistance`` with fields (na, nb, ...).

    Every field of every pair in one call: a generated function of one pair, mapped over
    the ``nb`` capsules of B and then the ``na`` of A (loops in the generated code, so a
    build takes about a second whatever the sizes), compiled where gcc is found
    (:func:`toolbox.reductions.compiled.compiled_or_interpreted`: the same bits as
    CasADi's virtual machine, which runs it otherwise); its outputs are written into one
    buffer that each call copies once, so the fields are contiguous arrays of their own.

    Parameters
    ----------
    na, nb : int
        Numbers of capsules on each side (fixed: the function is generated for them).
    compiled : bool, optional
        False keeps the function on CasADi's virtual machine.
    """

    def __init__(self, na: int, nb: int, compiled: bool = True) -> None:
        self.na, self.nb = int(na), int(nb)
        pairs = self.na * self.nb
        n_out = len(_FIELDS)
        # every capsule of B against one of A (a not mapped), then every capsule of A (B
        # not mapped): outputs (size, na nb), pair (i, j) in column i nb + j
        row = _pair_function().map(self.nb, [True, False], [False] * n_out)
        fun = row.map(self.na, [False, True], [False] * n_out)
        self._fun = compiled_or_interpreted(fun) if compiled else fun
        self._a = np.zeros((self.na, 7))                # column-major (7, na): a0 a1 ra
        self._b = np.zeros((self.nb, 7))                # (7, nb): b0 b1 rb
        self._flat = np.zeros(pairs * sum(size for _, size in _FIELDS))
        self._views, offset = [], 0
        for _, size in _FIELDS:
            self._views.append((offset, pairs * size,
                                (self.na, self.nb) + ((size,) if size > 1 else ())))
            offset += pairs * size
        self._buf, self._trigger = bind_buffers(
            self._fun, (self._a, self._b),
            [self._flat[start:start + size] for start, size, _ in self._views])

    def __call__(self, A0, A1, RA, B0, B1, RB) -> CapsuleDistance:
        """Distances and closest points of every pair (capsule i of A, capsule j of B):
        axis end points ``A0, A1`` (na, 3), ``B0, B1`` (nb, 3) and radii ``RA`` (na,),
        ``RB`` (nb,), m."""
        a, b = self._a, self._b
        a[:, :3], a[:, 3:6], a[:, 6] = A0, A1, RA
        b[:, :3], b[:, 3:6], b[:, 6] = B0, B1, RB
        self._trigger()
        flat = self._flat.copy()
        return CapsuleDistance(*(flat[start:start + size].reshape(shape)
                                 for start, size, shape in self._views))


def _pair_function() -> ca.Function:
    """``(a, b) -> the fields of _FIELDS`` for one pair of capsules: ``a = (a0, a1, ra)``,
    ``b = (b0, b1, rb)`` (7-vectors: axis end points and radius, m)."""
    a, b = ca.SX.sym("a", 7), ca.SX.sym("b", 7)
    a0, a1, ra, b0, b1, rb = a[:3], a[3:6], a[6], b[:3], b[3:6], b[6]
    dist, s, t, n = segment_distance_sx(a0, a1, b0, b1)
    # the closest axis points as segment_distance_sx forms them
    axis_a, axis_b = a0 + s * (a1 - a0), b0 + t * (b1 - b0)
    fields = {"distance": (dist - ra) - rb, "p_a": axis_a + ra * n, "p_b": axis_b - rb * n,
              "normal": n, "axis_a": axis_a, "axis_b": axis_b, "s": s, "t": t}
    return ca.Function("capsule_pair_distance", [a, b], [fields[name] for name, _ in _FIELDS])


def segment_distance_sx(a0, a1, b0, b1):
    """SX closest points of two axis segments: ``(axis distance, s, t, unit normal)``.

    The expressions of :class:`PairwiseCapsuleDistance` for one pair (3-vectors in, m);
    the capsule distance is the axis distance minus both radii.  Code generation of
    these expressions gives the same numbers as the Python hot path.
    """
    s, t = _segment_pair(a0, a1, b0, b1)
    pa, pb = a0 + s * (a1 - a0), b0 + t * (b1 - b0)
    return ca.norm_2(pb - pa), s, t, _normal(pa, pb, a0, a1, b0, b1)


def axis_distances_sx(A, B):
    """SX axis distances of every pair of segments, ``(na nb,)`` with ``i`` major: ``A``
    (6, na) and ``B`` (6, nb) hold the segments as columns (start point, end point; m).
    The same expressions as :class:`PairwiseCapsuleDistance`'s distances (a function of
    them alone gives its numbers bit for bit): for a caller that needs only the smallest
    distance, many instants at once."""
    na, nb = A.shape[1], B.shape[1]
    return ca.vertcat(*[segment_distance_sx(A[:3, i], A[3:, i], B[:3, j], B[3:, j])[0]
                        for i in range(na) for j in range(nb)])


_CACHE: dict[tuple[int, int], PairwiseCapsuleDistance] = {}


def fast_pairwise_capsule_distance(A0, A1, RA, B0, B1, RB) -> CapsuleDistance:
    """:func:`toolbox.geometry.pairwise_capsule_distance` through a generated function,
    built once per pair of sizes (the first call for a new size costs ~0.1 s)."""
    key = (len(A0), len(B0))
    if key not in _CACHE:
        _CACHE[key] = PairwiseCapsuleDistance(*key)
    return _CACHE[key](A0, A1, RA, B0, B1, RB)
