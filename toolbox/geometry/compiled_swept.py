"""Swept capsules as a generated CasADi function (the control loop's hot path).

:func:`toolbox.geometry.swept_capsules` for a fixed number of capsules: the same
floating-point operations in the same order (the end points' speeds summed as NumPy's
reduction sums three squares, the reach bounds as :func:`~toolbox.geometry.reach_bound`
writes them), written in SX for one capsule and mapped over the capsules, compiled where
gcc is found (:func:`toolbox.reductions.compiled.compiled_or_interpreted`: the virtual
machine's bits otherwise) and evaluated through a preallocated buffer.  About forty small
NumPy operations become one call and the input checks: about 25 us for a person's nine
capsules instead of about 55 (a micro-benchmark; more in the control loop).  The inputs
are checked exactly as the NumPy version checks them (the same errors); that version
stays the reference (tests/test_geometry.py compares every field bit for bit).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ..buffers import bind_buffers
from ..reductions.compiled import compiled_or_interpreted
from .swept import SweptCapsules, check_horizon_and_bounds, check_speeds, swept_capsules

__all__ = ["CompiledSweptCapsules", "fast_swept_capsules"]

#: Per capsule in: p0, p1, v0, v1 (3 each), radius, v_max, a_max.
_N_IN = 15
#: Per capsule out, in this order, and their sizes.
_OUTS = (("p0", 3), ("p1", 3), ("radius", 1), ("growth", 1), ("shifted", 1), ("s0", 1),
         ("s1", 1))


def _capsule_function() -> ca.Function:
    """``(x, T, allow_shift) -> _OUTS`` for one capsule, ``x`` as :data:`_N_IN`."""
    x, T, allow = ca.SX.sym("x", _N_IN), ca.SX.sym("T"), ca.SX.sym("allow_shift")
    p0, p1, v0, v1 = x[0:3], x[3:6], x[6:9], x[9:12]
    radius, v_max, a_max = x[12], x[13], x[14]
    s0, s1 = ca.norm_2(v0), ca.norm_2(v1)            # (x0 x0 + x1 x1) + x2 x2, as NumPy
    drift = 0.5 * a_max * T * T                       # reach_bound's expressions
    reach = v_max * T
    fix0, fix1 = ca.fmin(s0 * T + drift, reach), ca.fmin(s1 * T + drift, reach)
    mid0 = 0.5 * s0 * T + ca.fmin(drift, reach)
    mid1 = 0.5 * s1 * T + ca.fmin(drift, reach)
    grow_fix, grow_mid = ca.fmax(fix0, fix1), ca.fmax(mid0, mid1)
    shifted = ca.if_else(allow > 0.5, grow_mid < grow_fix, 0.0)
    growth = ca.if_else(shifted, grow_mid, grow_fix)
    half_T = 0.5 * T
    q0 = ca.if_else(shifted, p0 + half_T * v0, p0)
    q1 = ca.if_else(shifted, p1 + half_T * v1, p1)
    return ca.Function("swept_capsule", [x, T, allow],
                       [q0, q1, radius + growth, growth, shifted, s0, s1])


class CompiledSweptCapsules:
    """Callable with :func:`~toolbox.geometry.swept_capsules`'s arguments for ``nb``
    capsules of shape (nb, 3) and (nb,), returning its :class:`SweptCapsules` bit for bit.

    Parameters
    ----------
    nb : int
        Number of capsules (fixed: the function is generated for it).
    compiled : bool, optional
        False keeps the function on CasADi's virtual machine.
    """

    def __init__(self, nb: int, compiled: bool = True) -> None:
        self.nb = int(nb)
        fun = _capsule_function().map(self.nb, [False, True, True], [False] * len(_OUTS))
        self._fun = compiled_or_interpreted(fun) if compiled else fun
        self._x = np.zeros((self.nb, _N_IN))            # column-major (15, nb)
        self._T, self._allow = np.zeros(1), np.zeros(1)
        self._out = [np.zeros((self.nb, size)) if size > 1 else np.zeros(self.nb)
                     for _, size in _OUTS]
        self._buf, self._trigger = bind_buffers(self._fun, (self._x, self._T, self._allow),
                                                self._out)

    def __call__(self, p0: ArrayLike, p1: ArrayLike, v0: ArrayLike, v1: ArrayLike,
                 radius: ArrayLike, horizon: float, v_max: ArrayLike, a_max: ArrayLike, *,
                 allow_shift: bool = True) -> SweptCapsules:
        """As :func:`~toolbox.geometry.swept_capsules` (m, m/s, s, m/s^2; the same
        errors)."""
        T, v_max, a_max = check_horizon_and_bounds(horizon, v_max, a_max)
        x = self._x
        x[:, 0:3], x[:, 3:6], x[:, 6:9], x[:, 9:12] = p0, p1, v0, v1
        x[:, 12], x[:, 13], x[:, 14] = radius, v_max, a_max
        self._T[0], self._allow[0] = T, 1.0 if allow_shift else 0.0
        self._trigger()
        q0, q1, rad, growth, shifted, s0, s1 = self._out
        check_speeds(s0, s1, v_max)
        return SweptCapsules(q0.copy(), q1.copy(), rad.copy(), growth.copy(), shifted > 0.5)


_CACHE: dict[int, CompiledSweptCapsules] = {}


def fast_swept_capsules(p0, p1, v0, v1, radius, horizon: float, v_max, a_max, *,
                        allow_shift: bool = True) -> SweptCapsules:
    """:func:`~toolbox.geometry.swept_capsules` through :class:`CompiledSweptCapsules`
    for capsules given as (nb, 3) and (nb,) arrays (one gcc build per ``nb``, about 0.3 s,
    cached on disk), the NumPy version for any other shape."""
    p0 = np.asarray(p0, dtype=float)
    if p0.ndim != 2 or p0.shape[1] != 3 or p0.shape[0] == 0:
        return swept_capsules(p0, p1, v0, v1, radius, horizon, v_max, a_max,
                              allow_shift=allow_shift)
    nb = p0.shape[0]
    if nb not in _CACHE:
        _CACHE[nb] = CompiledSweptCapsules(nb)
    return _CACHE[nb](p0, p1, v0, v1, radius, horizon, v_max, a_max,
                      allow_shift=allow_shift)
