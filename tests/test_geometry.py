"""Capsule distances against Coal, an exact reference and dense sampling; swept volumes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolbox.errors import ModelError
from toolbox.geometry import (
    capsule_distance,
    pairwise_capsule_distance,
    point_segment_distance,
    segment_closest_points,
    swept_capsules,
)

coal = pytest.importorskip("coal")

# Coal's capsule-capsule distance (src/distance/capsule_capsule.cpp) follows Ericson's
# algorithm and, when the Gram determinant a e - b^2 is below 100 machine epsilons, fixes
# s = 0 instead of minimising over s: exact for parallel segments, off by up to about
# angle * length for nearly parallel ones.  Where that branch fires we only require to be
# no worse than Coal, and compare with the exact reference instead.
COAL_PARALLEL_EPS = 100 * np.finfo(float).eps


# ------------------------------------------------------------------------------ fixtures

def _rotation_z_to(d: np.ndarray) -> np.ndarray:
    z = np.array([0.0, 0.0, 1.0])
    d = d / np.linalg.norm(d)
    v, c = np.cross(z, d), float(d @ z)
    if np.linalg.norm(v) < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _coal_capsule(p0: np.ndarray, p1: np.ndarray, r: float):
    length = float(np.linalg.norm(p1 - p0))
    R = _rotation_z_to(p1 - p0) if length > 0 else np.eye(3)
    return coal.Capsule(r, length), coal.Transform3s(R, 0.5 * (p0 + p1))


def coal_distance(a0, a1, ra, b0, b1, rb):
    """Coal's signed distance, witness points and normal, pair by pair."""
    n = len(a0)
    dist, wa, wb = np.empty(n), np.empty((n, 3)), np.empty((n, 3))
    req = coal.DistanceRequest()
    for i in range(n):
        ga, ta = _coal_capsule(a0[i], a1[i], ra[i])
        gb, tb = _coal_capsule(b0[i], b1[i], rb[i])
        res = coal.DistanceResult()
        dist[i] = coal.distance(ga, ta, gb, tb, req, res)
        wa[i], wb[i] = res.getNearestPoint1(), res.getNearestPoint2()
    return dist, wa, wb


def exact_segment_distance(a0, a1, b0, b1, iterations: int = 200) -> np.ndarray:
    """Reference: ternary search of the convex s -> dist(A(s), segment B), vectorised."""
    lo, hi = np.zeros(len(a0)), np.ones(len(a0))

    def g(s):
        return point_segment_distance(a0 + s[:, None] * (a1 - a0), b0, b1)

    for _ in range(iterations):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        left = g(m1) < g(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    return np.minimum.reduce([g(lo), g(hi), g(np.zeros_like(lo)), g(np.ones_like(lo))])


def random_pairs(rng: np.random.Generator, n: int, kind: str):
    """Segment pairs of a given kind; lengths and offsets of robot/human size (m)."""
    a0 = rng.normal(scale=0.5, size=(n, 3))
    a1 = a0 + rng.normal(scale=0.4, size=(n, 3))
    if kind == "general":
        b0 = rng.normal(scale=0.5, size=(n, 3))
        b1 = b0 + rng.normal(scale=0.4, size=(n, 3))
    elif kind == "crossing":  # both segments pass through a common interior point
        x = a0 + rng.uniform(0.05, 0.95, size=(n, 1)) * (a1 - a0)
        d = rng.normal(scale=0.4, size=(n, 3))
        lam = rng.uniform(0.05, 0.95, size=(n, 1))
        b0, b1 = x - lam * d, x + (1 - lam) * d
    elif kind == "near_parallel":
        b0 = a0 + rng.normal(scale=0.2, size=(n, 3))
        scale = 10.0 ** rng.uniform(-12, -4, size=(n, 1))
        b1 = b0 + (a1 - a0) * rng.uniform(0.3, 1.5, size=(n, 1)) + scale * rng.normal(size=(n, 3))
    elif kind == "parallel":
        b0 = a0 + rng.normal(scale=0.2, size=(n, 3))
        b1 = b0 + (a1 - a0) * rng.uniform(-1.5, 1.5, size=(n, 1))
    elif kind == "degenerate":  # one or both segments are points
        b0 = rng.normal(scale=0.5, size=(n, 3))
        b1 = b0.copy()
        a1[: n // 2] = a0[: n // 2]
    else:
        raise ValueError(kind)
    ra = rng.uniform(0.02, 0.2, n)
    rb = rng.uniform(0.02, 0.2, n)
    return a0, a1, ra, b0, b1, rb


KINDS = ["general", "crossing", "near_parallel", "parallel", "degenerate"]


# ----------------------------------------------------------------------- capsule distance

@pytest.mark.parametrize("kind", KINDS)
def test_distance_matches_exact_reference(kind):
    rng = np.random.default_rng(KINDS.index(kind))
    a0, a1, ra, b0, b1, rb = random_pairs(rng, 3000, kind)
    res = capsule_distance(a0, a1, ra, b0, b1, rb)
    ref = exact_segment_distance(a0, a1, b0, b1) - ra - rb
    np.testing.assert_allclose(res.distance, ref, rtol=0, atol=1e-10)
    if kind == "crossing":
        np.testing.assert_allclose(res.distance, -ra - rb, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_distance_matches_coal(kind):
    rng = np.random.default_rng(10 + KINDS.index(kind))
    a0, a1, ra, b0, b1, rb = random_pairs(rng, 1500, kind)
    res = capsule_distance(a0, a1, ra, b0, b1, rb)
    d_coal, wa, wb = coal_distance(a0, a1, ra, b0, b1, rb)
    d1, d2 = a1 - a0, b1 - b0
    gram = np.einsum("ij,ij->i", d1, d1) * np.einsum("ij,ij->i", d2, d2) - np.einsum(
        "ij,ij->i", d1, d2) ** 2
    coal_exact = (gram > COAL_PARALLEL_EPS) | (kind in ("parallel", "degenerate"))
    np.testing.assert_allclose(res.distance[coal_exact], d_coal[coal_exact], atol=1e-9)
    # Coal's answer is the distance of a feasible pair, so never below the true minimum.
    assert np.all(res.distance <= d_coal + 1e-12)
    if kind == "general":
        # Unique minimiser and separated capsules: the witness points must agree too.
        sep = res.distance > 1e-3
        np.testing.assert_allclose(res.p_a[sep], wa[sep], atol=1e-8)
        np.testing.assert_allclose(res.p_b[sep], wb[sep], atol=1e-8)


def test_distance_against_dense_sampling():
    rng = np.random.default_rng(3)
    pairs = [random_pairs(rng, 60, k) for k in ("general", "crossing", "near_parallel")]
    a0, a1, ra, b0, b1, rb = (np.concatenate(x) for x in zip(*pairs, strict=True))
    res = capsule_distance(a0, a1, ra, b0, b1, rb)
    grid = np.linspace(0.0, 1.0, 301)
    pa = a0[:, None, :] + grid[None, :, None] * (a1 - a0)[:, None, :]
    pb = b0[:, None, :] + grid[None, :, None] * (b1 - b0)[:, None, :]
    sampled = np.min(np.linalg.norm(pa[:, :, None] - pb[:, None, :], axis=-1), axis=(1, 2))
    seg = res.distance + ra + rb
    # Sampling only ever finds feasible pairs; it can miss the minimum by half a grid step
    # along each segment.
    slack = 0.5 * (grid[1] - grid[0]) * (np.linalg.norm(a1 - a0, axis=1)
                                         + np.linalg.norm(b1 - b0, axis=1))
    assert np.all(seg <= sampled + 1e-12)
    assert np.all(seg >= sampled - slack - 1e-12)


def test_witness_points_normal_and_parameters_are_consistent():
    rng = np.random.default_rng(4)
    pairs = [random_pairs(rng, 500, k) for k in KINDS]
    a0, a1, ra, b0, b1, rb = (np.concatenate(x) for x in zip(*pairs, strict=True))
    res = capsule_distance(a0, a1, ra, b0, b1, rb)
    np.testing.assert_allclose(np.linalg.norm(res.normal, axis=-1), 1.0, atol=1e-12)
    assert np.all((res.s >= 0) & (res.s <= 1) & (res.t >= 0) & (res.t <= 1))
    np.testing.assert_allclose(res.axis_a, a0 + res.s[:, None] * (a1 - a0), atol=1e-12)
    np.testing.assert_allclose(res.axis_b, b0 + res.t[:, None] * (b1 - b0), atol=1e-12)
    np.testing.assert_allclose(res.p_a, res.axis_a + ra[:, None] * res.normal, atol=1e-12)
    np.testing.assert_allclose(res.p_b - res.p_a, res.distance[:, None] * res.normal,
                               atol=1e-10)
    # Swapping the capsules swaps the points and flips the normal (away from touching axes).
    swapped = capsule_distance(b0, b1, rb, a0, a1, ra)
    np.testing.assert_allclose(swapped.distance, res.distance, atol=1e-12)
    apart = res.distance + ra + rb > 1e-9
    np.testing.assert_allclose(swapped.normal[apart], -res.normal[apart], atol=1e-9)


def test_normal_fallbacks_when_axes_touch():
    # Crossing axes: the common perpendicular, oriented from A's centre towards B's.
    res = capsule_distance([0, 0, 0], [1, 0, 0], 0.1, [0.5, -1, 0.0], [0.5, 1, 0.0], 0.1)
    np.testing.assert_allclose(res.distance, -0.2)
    np.testing.assert_allclose(np.abs(res.normal), [0, 0, 1])
    res = capsule_distance([0, 0, 0], [1, 0, 0], 0.1, [0.5, -1, -1], [0.5, 1, 1], 0.1)
    assert res.normal @ np.array([0.0, -1.0, 1.0]) / np.sqrt(2) == pytest.approx(1.0)
    # Collinear overlapping axes: a unit vector perpendicular to the axis.
    res = capsule_distance([0, 0, 0], [1, 0, 0], 0.1, [0.5, 0, 0], [2, 0, 0], 0.1)
    assert abs(res.normal[0]) < 1e-12
    assert np.linalg.norm(res.normal) == pytest.approx(1.0)
    # Two spheres at the same centre: +z.
    res = capsule_distance([1, 1, 1], [1, 1, 1], 0.1, [1, 1, 1], [1, 1, 1], 0.2)
    np.testing.assert_allclose(res.normal, [0, 0, 1])
    np.testing.assert_allclose(res.distance, -0.3)


def test_segment_closest_points_special_cases():
    # Parallel, overlapping: any minimising pair, at distance 1.
    s, t, pa, pb = segment_closest_points([0, 0, 0], [2, 0, 0], [1, 1, 0], [3, 1, 0])
    assert np.linalg.norm(pa - pb) == pytest.approx(1.0)
    # Parallel, disjoint along the axis: the facing end points.
    s, t, pa, pb = segment_closest_points([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 1, 0])
    np.testing.assert_allclose([s, t], [1.0, 0.0])
    # A point against a segment, and two points.
    s, t, pa, pb = segment_closest_points([0.3, 1, 0], [0.3, 1, 0], [0, 0, 0], [1, 0, 0])
    np.testing.assert_allclose(pb, [0.3, 0, 0])
    s, t, pa, pb = segment_closest_points([0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 1])
    np.testing.assert_allclose(np.linalg.norm(pa - pb), 1.0)


def test_pairwise_matches_pair_by_pair():
    rng = np.random.default_rng(5)
    A0, A1 = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    B0, B1 = rng.normal(size=(9, 3)), rng.normal(size=(9, 3))
    RA, RB = rng.uniform(0.01, 0.1, 7), rng.uniform(0.01, 0.1, 9)
    res = pairwise_capsule_distance(A0, A1, RA, B0, B1, RB)
    assert res.distance.shape == (7, 9) and res.normal.shape == (7, 9, 3)
    for i in range(7):
        for j in range(9):
            one = capsule_distance(A0[i], A1[i], RA[i], B0[j], B1[j], RB[j])
            assert res.distance[i, j] == pytest.approx(float(one.distance), abs=1e-14)
            np.testing.assert_allclose(res.p_a[i, j], one.p_a, atol=1e-14)


_coord = st.floats(-2.0, 2.0, allow_nan=False)
_point = st.tuples(_coord, _coord, _coord)


@settings(max_examples=200, deadline=None)
@given(_point, _point, _point, _point, st.floats(0.0, 3.0), st.floats(-3.0, 3.0))
def test_distance_is_invariant_under_rigid_motion(a0, a1, b0, b1, angle, shift):
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.array(
        [[1, 0, 0], [0, c, -s], [0, s, c]])
    off = np.array([shift, -shift, 0.5 * shift])
    pts = [np.array(p, dtype=float) for p in (a0, a1, b0, b1)]
    d = capsule_distance(pts[0], pts[1], 0.05, pts[2], pts[3], 0.07).distance
    moved = [R @ p + off for p in pts]
    dm = capsule_distance(moved[0], moved[1], 0.05, moved[2], moved[3], 0.07).distance
    assert float(dm) == pytest.approx(float(d), abs=1e-12)


def test_points_must_be_three_dimensional():
    with pytest.raises(ValueError, match="last dimension of 3"):
        capsule_distance([0, 0], [1, 0], 0.1, [0, 0, 0], [1, 0, 0], 0.1)


# ------------------------------------------------------------------------- swept volumes

def _inside(p0, p1, r, q0, q1, R) -> np.ndarray:
    """Capsule (p0, p1, r) inside capsule (q0, q1, R): both end points within R - r of the
    outer axis, which suffices because the outer capsule shrunk by r is convex."""
    return ((point_segment_distance(p0, q0, q1) <= R - r + 1e-12)
            & (point_segment_distance(p1, q0, q1) <= R - r + 1e-12))


def test_swept_capsule_contains_worst_case_rigid_motions():
    """Rigid capsules pushed with the largest acceleration, in random directions, clamped at
    the speed bound, stay inside their swept capsule for the whole horizon."""
    rng = np.random.default_rng(6)
    n, T, v_max, a_max, dt = 400, 0.25, 2.0, 5.0, 0.001
    p0 = rng.normal(size=(n, 3))
    axis = rng.normal(size=(n, 3))
    axis *= 0.3 / np.linalg.norm(axis, axis=1, keepdims=True)
    speed = rng.uniform(0.0, 1.0, size=(n, 1)) * v_max
    lin = rng.normal(size=(n, 3))
    lin *= speed / np.linalg.norm(lin, axis=1, keepdims=True)
    omega = rng.normal(size=(n, 3)) * 0.5  # slow spin, so end-point speeds stay in bound
    acc = rng.normal(size=(n, 3))
    acc *= 0.95 * a_max / np.linalg.norm(acc, axis=1, keepdims=True)
    v0_, v1_ = lin, lin + np.cross(omega, axis)
    keep = (np.linalg.norm(v0_, axis=1) < v_max) & (np.linalg.norm(v1_, axis=1) < v_max)
    p0, axis, lin, omega, acc = p0[keep], axis[keep], lin[keep], omega[keep], acc[keep]
    r = np.full(len(p0), 0.05)
    sw = swept_capsules(p0, p0 + axis, lin, lin + np.cross(omega, axis), r, T, v_max, a_max)
    pos, vel, ax = p0.copy(), lin.copy(), axis.copy()
    for _ in range(int(round(T / dt))):
        # The spin's centripetal acceleration is small (|omega|^2 |axis|), inside the margin.
        vel = vel + acc * dt
        over = np.linalg.norm(vel, axis=1, keepdims=True) / (0.9 * v_max)
        vel = vel / np.maximum(over, 1.0)
        pos = pos + vel * dt
        ax = ax + np.cross(omega, ax) * dt
        ax *= 0.3 / np.linalg.norm(ax, axis=1, keepdims=True)  # rigid: constant length
        assert np.all(_inside(pos, pos + ax, r, sw.p0, sw.p1, sw.radius))


def test_swept_growth_formula_and_choice():
    T, v_max, a_max = 0.25, 1.6, 5.0
    p0, p1 = np.zeros(3), np.array([0.3, 0, 0])
    still = swept_capsules(p0, p1, np.zeros(3), np.zeros(3), 0.1, T, v_max, a_max)
    assert float(still.growth) == pytest.approx(0.5 * a_max * T * T)
    assert not still.shifted
    v = np.array([0, 1.2, 0])
    moving = swept_capsules(p0, p1, v, v, 0.1, T, v_max, a_max)
    assert bool(moving.shifted)
    assert float(moving.growth) == pytest.approx(0.5 * 1.2 * T + 0.5 * a_max * T * T)
    np.testing.assert_allclose(moving.p0, p0 + v * T / 2)
    fixed = swept_capsules(p0, p1, v, v, 0.1, T, v_max, a_max, allow_shift=False)
    assert float(fixed.growth) == pytest.approx(min(1.2 * T + 0.5 * a_max * T * T, v_max * T))


def test_swept_rejects_bad_inputs():
    z = np.zeros(3)
    with pytest.raises(ModelError, match="horizon"):
        swept_capsules(z, z, z, z, 0.1, -0.1, 1.6, 5.0)
    with pytest.raises(ModelError, match="faster than its speed bound"):
        swept_capsules(z, z, np.array([2.0, 0, 0]), z, 0.1, 0.25, 1.6, 5.0)
    with pytest.raises(ModelError, match="a_max"):
        swept_capsules(z, z, z, z, 0.1, 0.25, 1.6, -1.0)


def test_generated_pairwise_distance_equals_the_numpy_reference():
    """The control loop's generated (CasADi) distance agrees with the numpy version,
    parallel, crossing and zero-length segments included."""
    from toolbox.geometry import PairwiseCapsuleDistance, pairwise_capsule_distance

    rng = np.random.default_rng(7)
    fun = PairwiseCapsuleDistance(4, 9)
    for trial in range(200):
        A0 = rng.normal(size=(4, 3))
        A1 = A0 + rng.normal(size=(4, 3)) * rng.uniform(0, 1)
        B0 = rng.normal(size=(9, 3))
        B1 = B0 + ((A1[0] - A0[0]) * rng.uniform(-2, 2) if trial % 3 == 0
                   else rng.normal(size=(9, 3)))
        if trial % 7 == 0:
            B1[0] = B0[0]
        if trial % 11 == 0:                      # crossing axes
            B0[1], B1[1] = A0[2] - (A1[2] - A0[2]), A1[2] + (A1[2] - A0[2])
        RA, RB = rng.uniform(0.01, 0.1, 4), rng.uniform(0.01, 0.2, 9)
        got = fun(A0, A1, RA, B0, B1, RB)
        ref = pairwise_capsule_distance(A0, A1, RA, B0, B1, RB)
        np.testing.assert_allclose(got.distance, ref.distance, atol=1e-12)
        separated = ref.distance + RA[:, None] + RB[None] > 1e-6
        np.testing.assert_allclose(got.normal[separated], ref.normal[separated], atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(got.normal, axis=-1), 1.0, atol=1e-12)


def test_the_generated_distance_fields_are_the_documented_formulas_bit_for_bit():
    """Every field of the generated distance, compiled and on CasADi's virtual machine,
    is the formula of :class:`CapsuleDistance` evaluated in numpy from its distance,
    ``s``, ``t`` and ``normal``, to the last bit (the records of a closed loop do not
    depend on whether the machine has a compiler, nor changed when the fields moved into
    the generated code).  Sabotages: the distance as ``axis distance - (ra + rb)``, and
    FUNCTION_FLAGS with -ffast-math, fail (seen)."""
    from toolbox.geometry import PairwiseCapsuleDistance

    rng = np.random.default_rng(11)
    c, vm = PairwiseCapsuleDistance(4, 9), PairwiseCapsuleDistance(4, 9, compiled=False)
    for _ in range(50):
        A0, B0 = rng.normal(size=(4, 3)), rng.normal(size=(9, 3))
        A1, B1 = A0 + rng.normal(size=(4, 3)), B0 + rng.normal(size=(9, 3))
        RA, RB = rng.uniform(0.01, 0.1, 4), rng.uniform(0.01, 0.2, 9)
        got, ref = c(A0, A1, RA, B0, B1, RB), vm(A0, A1, RA, B0, B1, RB)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a, b)
            assert a.flags.c_contiguous
        axis_a = A0[:, None] + got.s[..., None] * (A1 - A0)[:, None]
        axis_b = B0[None] + got.t[..., None] * (B1 - B0)[None]
        v = axis_b - axis_a                       # |v| summed as CasADi's norm_2 does
        axis_dist = np.sqrt((v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])
                            + v[..., 2] * v[..., 2])
        np.testing.assert_array_equal(got.axis_a, axis_a)
        np.testing.assert_array_equal(got.axis_b, axis_b)
        np.testing.assert_array_equal(got.p_a, axis_a + RA[:, None, None] * got.normal)
        np.testing.assert_array_equal(got.p_b, axis_b - RB[None, :, None] * got.normal)
        np.testing.assert_array_equal(got.distance, axis_dist - RA[:, None] - RB[None])


def test_row_norms_are_numpys_norms_to_the_last_bit():
    """The control loop's norms (``row_norms``, without ``np.linalg.norm``'s dispatch)
    give numpy's bits, so the records did not change with them.  Sabotage: the norm
    as ``np.sqrt(np.einsum("...i,...i", v, v))``, fails (seen)."""
    from toolbox.geometry import row_norms

    rng = np.random.default_rng(5)
    for shape in ((9, 3), (4, 9, 3), (200, 7), (3,), (0, 3)):
        v = rng.normal(size=shape) * 10.0 ** rng.integers(-8, 8, size=shape)
        np.testing.assert_array_equal(row_norms(v), np.linalg.norm(v, axis=-1))


def _bounded_velocities(rng, nb, v_max):
    """Random end-point velocities below ``v_max`` (some at rest)."""
    v = rng.normal(size=(2, nb, 3)) * rng.uniform(0.0, 1.0, size=(2, nb, 1))
    return v * (0.99 * np.min(v_max) / max(np.linalg.norm(v, axis=-1).max(), 1e-9))


@pytest.mark.parametrize("compiled", [True, False])
def test_generated_swept_capsules_are_the_numpy_version_bit_for_bit(compiled):
    """CompiledSweptCapsules (the control loop's swept volumes) gives every field of
    swept_capsules to the last bit, shifted and fixed axes both, per-capsule and
    scalar bounds, at rest and moving, compiled and on the virtual machine; and the same
    errors.  Sabotages: the speed summed as v0 + (v1 + v2), and the drift as
    0.5 a (T T), fail (seen)."""
    from toolbox.geometry import CompiledSweptCapsules

    rng = np.random.default_rng(17)
    for nb in (1, 9):
        fun = CompiledSweptCapsules(nb, compiled=compiled)
        seen = set()
        for trial in range(60):
            p0, p1 = rng.normal(size=(2, nb, 3))
            v_max = rng.uniform(1.0, 2.5, nb) if trial % 2 else 1.6
            a_max = rng.uniform(0.0, 8.0, nb) if trial % 3 else 5.0
            v0, v1 = _bounded_velocities(rng, nb, v_max) * (trial % 5 != 0)
            radius, horizon = rng.uniform(0.02, 0.2, nb), float(rng.uniform(0.0, 1.5))
            for allow in (True, False):
                ref = swept_capsules(p0, p1, v0, v1, radius, horizon, v_max, a_max,
                                     allow_shift=allow)
                got = fun(p0, p1, v0, v1, radius, horizon, v_max, a_max, allow_shift=allow)
                seen.update(ref.shifted.tolist())
                for a, b in zip(got, ref, strict=True):
                    assert a.shape == b.shape and a.dtype == b.dtype
                    np.testing.assert_array_equal(a, b)
        assert seen == {True, False}
    z = np.zeros((1, 3))
    for args, match in (((z, z, z, z, [0.1], -0.1, 1.6, 5.0), "horizon"),
                        ((z, z, np.array([[2.0, 0, 0]]), z, [0.1], 0.25, 1.6, 5.0),
                         "faster than its speed bound"),
                        ((z, z, z, z, [0.1], 0.25, 1.6, -1.0), "a_max")):
        with pytest.raises(ModelError, match=match):
            CompiledSweptCapsules(1, compiled=compiled)(*args)
