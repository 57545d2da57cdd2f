"""Closest points and signed distances between segments and capsules (vectorised numpy).

A capsule is the set of points within radius ``r`` (m) of its axis segment ``[p0, p1]``.
Every function broadcasts over leading dimensions: arrays of shape ``(..., 3)`` for points
and ``(...,)`` for radii and parameters, so thousands of pairs cost one numpy pass.

The segment-segment problem minimises the convex quadratic
``|a0 + s (a1 - a0) - b0 - t (b1 - b0)|^2`` over the unit square ``(s, t)``.  Its minimum is
either the unconstrained stationary point (when that lies inside the square) or on one of the
four edges, where the problem is a one-dimensional clamped projection.  We evaluate those
five candidates exactly and keep the closest one.  No branch depends on a parallelism
threshold for correctness: at parallel or zero-length segments the stationary point is
simply discarded and the edges, which are exact there, give the answer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CapsuleDistance",
    "segment_closest_points",
    "point_segment_distance",
    "capsule_distance",
    "pairwise_capsule_distance",
]

FloatArray = NDArray[np.float64]

# Relative size of a vector, against the problem's length scale, below which it counts as zero
# (the axes touch, or a segment is a point).  Far below any distance of interest (1e-12 m on
# metre-sized geometry) and far above rounding of products of coordinates.
_ZERO_TOL = 1e-12


class CapsuleDistance(NamedTuple):
    """Result of :func:`capsule_distance`; all arrays share the broadcast leading shape.

    Attributes
    ----------
    distance : ndarray, shape (...,)
        Signed distance (m): axis-segment distance minus ``ra + rb``; negative means
        penetration by that depth.
    p_a, p_b : ndarray, shape (..., 3)
        Witness points on the capsule surfaces (m): ``p_a = axis_a + ra * normal`` and
        ``p_b = axis_b - rb * normal``.  When separated they are the closest points of the two
        capsules and ``|p_b - p_a| = distance``; under penetration ``p_a`` lies inside B and
        ``p_b`` inside A, and ``p_a - p_b = -distance * normal`` is still the translation
        along ``normal`` that would separate them.
    normal : ndarray, shape (..., 3)
        Unit vector from A to B along which the distance is measured (see
        :func:`capsule_distance` for the fallback when the axes intersect).
    axis_a, axis_b : ndarray, shape (..., 3)
        Closest points on the two axis segments (m).
    s, t : ndarray, shape (...,)
        Parameters in [0, 1] of ``axis_a`` on ``[a0, a1]`` and ``axis_b`` on ``[b0, b1]``.
    """

    distance: FloatArray
    p_a: FloatArray
    p_b: FloatArray
    normal: FloatArray
    axis_a: FloatArray
    axis_b: FloatArray
    s: FloatArray
    t: FloatArray


def _dot(x: FloatArray, y: FloatArray) -> FloatArray:
    return (x * y).sum(axis=-1)


def _safe_ratio(num: FloatArray, den: FloatArray) -> FloatArray:
    """``num / den`` clamped to [0, 1], and 0 where ``den`` is 0 (zero-length segment)."""
    pos = den > 0.0
    return np.where(pos, np.clip(num / np.where(pos, den, 1.0), 0.0, 1.0), 0.0)


def _as_points(*arrays: ArrayLike) -> list[FloatArray]:
    pts = [np.asarray(x, dtype=float) for x in arrays]
    for p in pts:
        if p.shape[-1:] != (3,):
            raise ValueError(f"points must have a last dimension of 3, got shape {p.shape}")
    return pts


def segment_closest_points(
    a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Closest points of segments ``[a0, a1]`` and ``[b0, b1]``.

    Parameters
    ----------
    a0, a1, b0, b1 : array_like, shape (..., 3)
        Segment end points (m), broadcastable against each other.

    Returns
    -------
    s, t : ndarray, shape (...,)
        Parameters in [0, 1] of the closest points.
    pa, pb : ndarray, shape (..., 3)
        Closest points ``a0 + s (a1 - a0)`` and ``b0 + t (b1 - b0)`` (m).

    Notes
    -----
    Exact (to rounding) for crossing, parallel, collinear and zero-length segments.  When the
    minimiser is not unique (overlapping parallel segments) one of the minimising pairs is
    returned, chosen deterministically by candidate order.
    """
    a0, a1, b0, b1 = _as_points(a0, a1, b0, b1)
    shape = np.broadcast_shapes(a0.shape, a1.shape, b0.shape, b1.shape)[:-1]
    d1 = a1 - a0
    d2 = b1 - b0
    r = a0 - b0
    # Every scalar below gets the full broadcast shape, so the candidates stack cleanly.
    zero = np.zeros(shape)
    a = _dot(d1, d1) + zero
    e = _dot(d2, d2) + zero
    b = _dot(d1, d2) + zero
    c = _dot(d1, r) + zero
    f = _dot(d2, r) + zero

    # The four edges of the unit square, each a clamped 1-D projection.
    s_cand = [np.zeros_like(a), np.ones_like(a), _safe_ratio(-c, a), _safe_ratio(b - c, a)]
    t_cand = [_safe_ratio(f, e), _safe_ratio(b + f, e), np.zeros_like(a), np.ones_like(a)]

    # The stationary point of the quadratic; only trusted when the segments are clearly not
    # parallel (the Gram determinant is a sin^2 of the angle times the squared lengths).  When
    # it is outside the square, clamping gives a feasible pair that the edges beat or equal.
    den = a * e - b * b
    ok = den > 1e-14 * a * e
    safe_den = np.where(ok, den, 1.0)
    s_cand.insert(0, np.clip((b * f - c * e) / safe_den, 0.0, 1.0))
    t_cand.insert(0, np.clip((a * f - b * c) / safe_den, 0.0, 1.0))

    s_all = np.stack(s_cand, axis=-1)
    t_all = np.stack(t_cand, axis=-1)
    diff = (r[..., None, :] + s_all[..., None] * d1[..., None, :]
            - t_all[..., None] * d2[..., None, :])
    sq = (diff * diff).sum(axis=-1)
    sq[..., 0] = np.where(ok, sq[..., 0], np.inf)
    best = np.argmin(sq, axis=-1)[..., None]
    s = np.take_along_axis(s_all, best, axis=-1)[..., 0]
    t = np.take_along_axis(t_all, best, axis=-1)[..., 0]
    pa = a0 + s[..., None] * d1
    pb = b0 + t[..., None] * d2
    return s, t, pa, pb


def point_segment_distance(p: ArrayLike, a0: ArrayLike, a1: ArrayLike) -> FloatArray:
    """Distance (m) from points ``p`` to segments ``[a0, a1]``, all shape (..., 3)."""
    p, a0, a1 = _as_points(p, a0, a1)
    d = a1 - a0
    lam = _safe_ratio(_dot(p - a0, d), _dot(d, d))
    return np.linalg.norm(p - a0 - lam[..., None] * d, axis=-1)


def _any_perpendicular(d: FloatArray) -> FloatArray:
    """A unit vector perpendicular to each ``d`` (``+z`` where ``d`` is zero)."""
    # Cross with the world axis least aligned with d: never degenerate for d != 0.
    axis = np.zeros_like(d)
    idx = np.argmin(np.abs(d), axis=-1)
    np.put_along_axis(axis, idx[..., None], 1.0, axis=-1)
    n = np.cross(d, axis)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), d.shape)
    return np.where(norm > 0.0, n / np.where(norm > 0.0, norm, 1.0), z)


def _unit(v: FloatArray, tol: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``v / |v|`` where ``|v| > tol`` (and ``v`` elsewhere), with that mask (..., 1)."""
    n = np.sqrt(_dot(v, v))[..., None]
    ok = n > tol[..., None]
    return v / np.where(ok, n, 1.0), ok


def _normal(
    axis_a: FloatArray, axis_b: FloatArray,
    a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray,
) -> FloatArray:
    """Unit normal from A to B, with fallbacks when the axes touch."""
    shape = axis_a.shape
    scale = 1.0 + np.maximum(np.maximum(np.abs(a0), np.abs(a1)),
                             np.maximum(np.abs(b0), np.abs(b1))).max(axis=-1)
    tol = _ZERO_TOL * scale + np.zeros(shape[:-1])
    # 1. The closest-point direction, whenever the axes are apart.  This is the common case,
    #    so the fallbacks are only computed when some pair needs one.
    n1, ok1 = _unit(axis_b - axis_a, tol)
    if np.all(ok1):
        return n1
    d1 = a1 - a0 + np.zeros(shape)
    d2 = b1 - b0 + np.zeros(shape)
    centres = 0.5 * (b0 + b1 - a0 - a1) + np.zeros(shape)
    # 2. Crossing axes: the common perpendicular of the two lines is the direction of the
    #    smallest translation that separates them; orient it from A's centre towards B's.
    n2, ok2 = _unit(np.cross(d1, d2),
                    _ZERO_TOL * np.sqrt(_dot(d1, d1) * _dot(d2, d2)) + tol * tol)
    n2 = np.where(_dot(n2, centres)[..., None] < 0.0, -n2, n2)
    # 3. Parallel or collinear touching axes (or a point on the other axis): the part of the
    #    centre offset perpendicular to the (longer) axis, else any perpendicular.
    dl = np.where((_dot(d1, d1) >= _dot(d2, d2))[..., None], d1, d2)
    dl_u, dl_ok = _unit(dl, tol)
    n3, ok3 = _unit(centres - _dot(centres, dl_u)[..., None] * dl_u, tol)
    n4 = _any_perpendicular(dl_u)
    # 4. Two coincident points: any fixed direction (+z).
    n5 = np.broadcast_to(np.array([0.0, 0.0, 1.0]), shape)
    n = np.where(dl_ok, np.where(ok3, n3, n4), n5)
    n = np.where(ok2, n2, n)
    return np.where(ok1, n1, n)


def capsule_distance(
    a0: ArrayLike, a1: ArrayLike, ra: ArrayLike, b0: ArrayLike, b1: ArrayLike, rb: ArrayLike
) -> CapsuleDistance:
    """Signed distance, witness points and normal between capsules A and B.

    Parameters
    ----------
    a0, a1 : array_like, shape (..., 3)
        Axis end points of capsule A (m).
    ra : array_like, shape (...,)
        Radius of A (m), >= 0.
    b0, b1 : array_like, shape (..., 3)
        Axis end points of capsule B (m).
    rb : array_like, shape (...,)
        Radius of B (m), >= 0.

    Returns
    -------
    CapsuleDistance
        Signed distance (negative = penetration depth), surface witness points, the axis
        closest points and their parameters, and the unit normal from A to B.

    Notes
    -----
    The normal is ``(axis_b - axis_a) / |axis_b - axis_a|`` when the axes are apart.  When
    they touch (the capsules interpenetrate by ``ra + rb``), it falls back, in order, to

    1. the common perpendicular ``d1 x d2`` of the two axes, oriented so that it points from
       A's centre towards B's centre (translating along it separates crossing lines fastest);
    2. for parallel axes, the component of the centre offset perpendicular to the axes;
    3. any unit vector perpendicular to the axes (a fixed construction);
    4. ``+z`` when both capsules are spheres at the same centre.

    The choice is deterministic (no random direction): the same geometry always gives the
    same normal, and where a sign has to be chosen (fallbacks 1 and 2) it is the one for
    which moving A along ``-normal`` takes A's centre away from B's.
    """
    a0, a1, b0, b1 = _as_points(a0, a1, b0, b1)
    ra = np.asarray(ra, dtype=float)
    rb = np.asarray(rb, dtype=float)
    s, t, pa, pb = segment_closest_points(a0, a1, b0, b1)
    normal = _normal(pa, pb, a0, a1, b0, b1)
    seg = np.sqrt(_dot(pb - pa, pb - pa))
    distance = seg - ra - rb
    p_a = pa + ra[..., None] * normal
    p_b = pb - rb[..., None] * normal
    return CapsuleDistance(distance, p_a, p_b, normal, pa, pb, s, t)


def pairwise_capsule_distance(
    A0: ArrayLike, A1: ArrayLike, RA: ArrayLike, B0: ArrayLike, B1: ArrayLike, RB: ArrayLike
) -> CapsuleDistance:
    """Distances between every capsule of set A and every capsule of set B.

    Parameters
    ----------
    A0, A1 : array_like, shape (na, 3)
        Axis end points of the capsules of A (m).
    RA : array_like, shape (na,)
        Radii of A (m).
    B0, B1 : array_like, shape (nb, 3)
        Axis end points of the capsules of B (m).
    RB : array_like, shape (nb,)
        Radii of B (m).

    Returns
    -------
    CapsuleDistance
        Fields of shape (na, nb) and (na, nb, 3); entry ``[i, j]`` is capsule ``A[i]``
        against ``B[j]``, with the normal pointing from ``A[i]`` to ``B[j]``.
    """
    A0, A1, B0, B1 = _as_points(A0, A1, B0, B1)
    RA = np.asarray(RA, dtype=float)
    RB = np.asarray(RB, dtype=float)
    return capsule_distance(
        A0[:, None, :], A1[:, None, :], RA[:, None],
        B0[None, :, :], B1[None, :, :], RB[None, :],
    )
