"""Keyframe tracks: C1 piecewise-cubic interpolation of scripted human coordinates.

A scripted motion must have a bounded acceleration everywhere, or no swept volume built on
an acceleration bound can contain it.  Piecewise-cubic Hermite interpolation gives a
continuous velocity and a piecewise-linear acceleration.  The knot slopes are the
shape-preserving ones of Fritsch and Carlson (with Brodlie's weights, as in PCHIP): zero at
local extrema and at repeated values, so a held pose is really held and a monotone move
never overshoots its keyframes.  The slopes at the first and last knots are zero: the
motion starts and ends at rest, and holding the end values outside the knot range keeps the
velocity continuous.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["KeyframeTrack"]

FloatArray = NDArray[np.float64]


def _shape_preserving_slopes(t: FloatArray, y: FloatArray) -> FloatArray:
    """Knot slopes (K, m) for knots ``t`` (K,) and values ``y`` (K, m)."""
    slopes = np.zeros_like(y)
    if len(t) < 3:
        return slopes
    h = np.diff(t)[:, None]
    secant = np.diff(y, axis=0) / h
    d0, d1 = secant[:-1], secant[1:]
    h0, h1 = h[:-1], h[1:]
    w1 = 2.0 * h1 + h0
    w2 = h1 + 2.0 * h0
    same_sign = d0 * d1 > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / d0 + w2 / d1)
    slopes[1:-1] = np.where(same_sign, harmonic, 0.0)
    return slopes


class KeyframeTrack:
    """Values of a few coordinates through keyframes, with their time derivatives.

    Parameters
    ----------
    times : array_like, shape (K,)
        Strictly increasing keyframe times (s).
    values : array_like, shape (K, m)
        Coordinate values at the keyframes (m or rad).
    """

    def __init__(self, times: ArrayLike, values: ArrayLike) -> None:
        self.times = np.asarray(times, dtype=float)
        self.values = np.asarray(values, dtype=float).reshape(len(self.times), -1)
        self.slopes = _shape_preserving_slopes(self.times, self.values)

    def __call__(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Values and rates at times ``t``.

        Parameters
        ----------
        t : array_like, shape (...)
            Times (s); before the first and after the last keyframe the end values hold.

        Returns
        -------
        value, rate : ndarray, shape (..., m)
            Coordinates (m or rad) and their derivatives (m/s or rad/s).
        """
        t = np.asarray(t, dtype=float)
        tk, yk, mk = self.times, self.values, self.slopes
        if len(tk) == 1:
            shape = (*t.shape, yk.shape[1])
            return np.broadcast_to(yk[0], shape).copy(), np.zeros(shape)
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
        h = (tk[i + 1] - tk[i])[..., None]
        s = np.clip((t - tk[i])[..., None] / h, 0.0, 1.0)
        s2, s3 = s * s, s * s * s
        y0, y1, m0, m1 = yk[i], yk[i + 1], mk[i] * h, mk[i + 1] * h
        value = ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0
                 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1)
        rate = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * m0
                + (-6 * s2 + 6 * s) * y1 + (3 * s2 - 2 * s) * m1) / h
        return value, rate
