"""Swept volumes of moving capsules under bounded speed and acceleration.

The controller sees a human limb (a capsule) only at the current time ``t``: the positions
``p0, p1`` and velocities ``v0, v1`` of its two axis end points.  Over the prediction horizon
``[t, t + T]`` every point of the human obeys ``|v| <= v_max`` and ``|a| <= a_max``.  This
module returns, for each capsule, one capsule that contains the limb at every time of the
horizon, for every motion within those bounds (Ragaglia et al.'s swept volume, in the
simplest closed form we can prove).

Why one end point's reachable set is bounded
    Integrating twice, ``p(t + tau) = p + v tau + e(tau)`` with ``|e(tau)| <= a_max tau^2 / 2``,
    and also ``|p(t + tau) - p| <= v_max tau``.  Two enclosures of the end point follow, for
    every ``tau`` in ``[0, T]``:

    * fixed centre ``p``:  ``delta_fix = min(|v| T + a_max T^2 / 2, v_max T)``;
    * moving centre ``c = p + v T / 2`` (the mid-horizon prediction):
      ``|p(t + tau) - c|`` is at most ``|v| |tau - T/2| + |e(tau)|`` and at most
      ``|p(t + tau) - p| + |v| T / 2``, hence
      ``delta_mid = |v| T / 2 + min(a_max T^2 / 2, v_max T)``.

    The second halves the velocity term, so it is the tighter one for a limb that moves, and
    it equals the first for a limb at rest.

Why the whole limb is then covered
    A limb is rigid and straight: at every time its capsule is the set of points within ``r``
    of the segment between its two end points.  A point of the axis is
    ``x = (1 - lam) p0 + lam p1`` with a fixed ``lam`` in [0, 1]; its distance to the point
    with the same ``lam`` on the enclosing axis ``[c0, c1]`` is at most
    ``(1 - lam) delta_0 + lam delta_1 <= max(delta_0, delta_1)`` by the triangle inequality.
    So the limb stays inside the capsule with axis ``[c0, c1]`` and radius
    ``r + max(delta_0, delta_1)``.  The argument never uses the axis length: it stays valid
    if a tracker reports end points whose distance drifts.  Rigidity does tell what cannot be
    gained: the length of a limb does not change, so the swept capsule cannot be shortened,
    and since ``(p1 - p0) . (v1 - v0) = 0`` for a rigid limb the mid-horizon axis
    ``c1 - c0 = (p1 - p0) + (v1 - v0) T / 2`` is only longer than the limb by a second-order
    amount.

For each capsule the enclosure (fixed or mid-horizon axis) with the smaller radius is
returned; both are valid, so is the choice.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ModelError

__all__ = ["SweptCapsules", "reach_bound", "swept_capsules"]

FloatArray = NDArray[np.float64]


class SweptCapsules(NamedTuple):
    """Capsules enclosing moving capsules over a horizon; leading shape as the inputs.

    Attributes
    ----------
    p0, p1 : ndarray, shape (..., 3)
        Axis end points of the swept capsules (m).
    radius : ndarray, shape (...,)
        Their radii (m): the limb radius plus ``growth``.
    growth : ndarray, shape (...,)
        Bound on the displacement of any point of the limb from the swept axis (m).
    shifted : ndarray of bool, shape (...,)
        True where the axis was moved to the mid-horizon prediction ``p + v T / 2``.
    """

    p0: FloatArray
    p1: FloatArray
    radius: FloatArray
    growth: FloatArray
    shifted: NDArray[np.bool_]


def row_norms(v: FloatArray) -> FloatArray:
    """Euclidean norms along the last axis of a real array (the units of ``v``):
    ``np.linalg.norm(v, axis=-1)``, the same floating-point operations without that
    function's dispatch, which costs several times the arithmetic on the control loop's
    small arrays."""
    return np.sqrt(np.add.reduce(v * v, axis=-1))


def reach_bound(
    speed: ArrayLike, horizon: float, v_max: ArrayLike, a_max: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Radii of the balls that contain a point over ``[t, t + horizon]``.

    Parameters
    ----------
    speed : array_like
        Current speed ``|v|`` of the point (m/s).
    horizon : float
        Look-ahead time ``T`` (s), >= 0.
    v_max : array_like
        Speed bound of the point (m/s), broadcastable to ``speed``.
    a_max : array_like
        Acceleration bound of the point (m/s^2), broadcastable to ``speed``.

    Returns
    -------
    delta_fix : ndarray
        Radius about the current position (m): ``min(|v| T + a T^2 / 2, v_max T)``.
    delta_mid : ndarray
        Radius about ``p + v T / 2`` (m): ``|v| T / 2 + min(a T^2 / 2, v_max T)``.
    """
    speed = np.asarray(speed, dtype=float)
    v_max = np.asarray(v_max, dtype=float)
    a_max = np.asarray(a_max, dtype=float)
    T = float(horizon)
    drift = 0.5 * a_max * T * T
    delta_fix = np.minimum(speed * T + drift, v_max * T)
    delta_mid = 0.5 * speed * T + np.minimum(drift, v_max * T)
    return delta_fix, delta_mid


def check_horizon_and_bounds(horizon: float, v_max: ArrayLike,
                             a_max: ArrayLike) -> tuple[float, FloatArray, FloatArray]:
    """``(T, v_max, a_max)`` as float and float arrays, or a ModelError naming the horizon
    (s) or the bound (m/s, m/s^2) that is negative or not finite."""
    T = float(horizon)
    if not np.isfinite(T) or T < 0.0:
        raise ModelError(f"horizon must be a finite time >= 0 s, got {horizon!r}")
    v_max = np.asarray(v_max, dtype=float)
    a_max = np.asarray(a_max, dtype=float)
    for name, val in (("v_max", v_max), ("a_max", a_max)):
        if not (np.isfinite(val).all() and (val >= 0.0).all()):
            raise ModelError(f"{name} must be finite and >= 0, got {val!r}")
    return T, v_max, a_max


def check_speeds(s0: FloatArray, s1: FloatArray, v_max: FloatArray) -> None:
    """A ModelError if an axis end point's speed ``s0``, ``s1`` (m/s) exceeds its bound
    ``v_max`` (m/s): the swept volume would not contain it."""
    # Rounding in a tracker or a finite difference may put a speed a hair above its bound.
    limit = v_max + 1e-9 * (1.0 + v_max)
    if (s0 > limit).any() or (s1 > limit).any():
        worst = float(np.max(np.maximum(s0, s1) - v_max))
        raise ModelError(
            f"a capsule end point moves faster than its speed bound (by {worst:.3g} m/s): "
            "the swept volume would not contain it; raise v_max or check the velocities"
        )


def swept_capsules(
    p0: ArrayLike,
    p1: ArrayLike,
    v0: ArrayLike,
    v1: ArrayLike,
    radius: ArrayLike,
    horizon: float,
    v_max: ArrayLike,
    a_max: ArrayLike,
    *,
    allow_shift: bool = True,
) -> SweptCapsules:
    """Capsules that contain rigid moving capsules over the next ``horizon`` seconds.

    Parameters
    ----------
    p0, p1 : array_like, shape (..., 3)
        Current axis end points of the capsules (m).
    v0, v1 : array_like, shape (..., 3)
        Current velocities of those end points (m/s).
    radius : array_like, shape (...,)
        Capsule radii (m).
    horizon : float
        Prediction horizon ``T`` (s), e.g. ``N * Ts = 5 * 0.05``.
    v_max : array_like, shape (...,) or scalar
        Speed bound of every point of each capsule (m/s), e.g. 1.6 for the body and 2.0 for
        arms and hands (ISO/TS 15066).
    a_max : array_like, shape (...,) or scalar
        Acceleration bound of every point of each capsule (m/s^2).
    allow_shift : bool, optional
        If False, always keep the current axis (``delta_fix``); default True picks the
        tighter of the two enclosures per capsule (see the module notes).

    Returns
    -------
    SweptCapsules
        Axis, radius and growth of each swept capsule.

    Raises
    ------
    ModelError
        If the horizon or a bound is negative or not finite, or if a current speed already
        exceeds its bound (the enclosure would then be unsound).
    """
    p0, p1, v0, v1 = (np.asarray(x, dtype=float) for x in (p0, p1, v0, v1))
    radius = np.asarray(radius, dtype=float)
    T, v_max, a_max = check_horizon_and_bounds(horizon, v_max, a_max)
    s0, s1 = row_norms(v0), row_norms(v1)
    check_speeds(s0, s1, v_max)
    fix0, mid0 = reach_bound(s0, T, v_max, a_max)
    fix1, mid1 = reach_bound(s1, T, v_max, a_max)
    grow_fix = np.maximum(fix0, fix1)
    grow_mid = np.maximum(mid0, mid1)
    shifted = grow_mid < grow_fix if allow_shift else np.zeros(grow_fix.shape, dtype=bool)
    growth = np.where(shifted, grow_mid, grow_fix)
    half_T = 0.5 * T
    q0 = np.where(shifted[..., None], p0 + half_T * v0, p0)
    q1 = np.where(shifted[..., None], p1 + half_T * v1, p1)
    return SweptCapsules(q0, q1, radius + growth, growth, shifted)
