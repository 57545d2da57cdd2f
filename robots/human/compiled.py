"""The capsule end-point velocities of :class:`~robots.human.model.HumanModel` as one
generated function, for checking a script against its bounds at thousands of instants.

The velocity of an end point is the directional derivative of the forward kinematics
along the coordinate rates, here by CasADi's forward mode (``jtimes``) on a symbolic copy
of the chain, mapped over a block of instants and compiled where gcc is found
(:func:`toolbox.reductions.compiled.compiled_or_interpreted`; CasADi's virtual machine
otherwise).  The numpy model (complex step) stays the reference: the two agree to
rounding (tests/test_human_compiled.py), and the scenario's bounds check reaches the same
verdict with either.  About 0.14 s of the 0.2 s a random scenario took to validate went
into the numpy kinematics of its 18 000 states.

The chain is written here afresh from :class:`~robots.human.model.Anthropometry`, not
derived from the numpy code, so that a slip in one shows against the other.
"""

from __future__ import annotations

import threading
from functools import cache

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.buffers import bind_buffers
from toolbox.reductions.compiled import compiled_or_interpreted

from .model import CAPSULE_NAMES, COORDINATES, Anthropometry

__all__ = ["CapsuleVelocities", "capsule_velocities"]

#: Instants per call of the generated function (a 2 s window of the 5 ms check grid, three
#: times: at t, t + h and t - h).
BLOCK = 1200

_N_Q = len(COORDINATES)
_N_C = len(CAPSULE_NAMES)


def _rx(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def _ry(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def _rz(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _end_points(body: Anthropometry, q: ca.SX) -> tuple[list, list]:
    """Axis start and end points (3-vectors, scene frame up to a constant height) of the
    nine capsules, in the order of CAPSULE_NAMES."""
    b = body
    hip = ca.vertcat(q[0], q[1], 0)            # a constant height does not move
    R_heading = _rz(q[2])
    R_trunk = R_heading @ _ry(q[3])
    up = ca.DM([0, 0, 1])
    lateral = R_heading @ ca.DM([0, b.pelvis_half_width, 0])
    neck = hip + b.torso_length * (R_trunk @ up)
    head0 = neck + b.head_offset * (R_trunk @ up)
    head1 = head0 + b.head_length * (R_trunk @ up)
    starts, ends = [hip - lateral, hip, head0], [hip + lateral, neck, head1]
    for sign, a in ((1.0, q[4:8]), (-1.0, q[8:12])):
        shoulder = hip + R_trunk @ ca.DM([0, sign * b.shoulder_half_width,
                                          b.torso_length - b.shoulder_drop])
        # the right arm mirrors the left: rotations about the forward and vertical axes
        # change sense
        R_upper = R_trunk @ _ry(-a[0]) @ _rx(sign * a[1]) @ _rz(sign * a[2])
        elbow = shoulder - b.upper_arm_length * (R_upper @ up)
        down = -(R_upper @ _ry(-a[3]) @ up)
        wrist = elbow + b.forearm_length * down
        hand_end = wrist + (b.hand_length - b.hand_radius) * down
        starts += [shoulder, elbow, wrist]
        ends += [elbow, wrist, hand_end]
    return starts, ends


@cache
def _velocity_function(body: Anthropometry, compiled: bool) -> ca.Function:
    q, qdot = ca.SX.sym("q", _N_Q), ca.SX.sym("qdot", _N_Q)
    starts, ends = _end_points(body, q)
    P = ca.vertcat(*starts, *ends)                         # (2 * 9 * 3,)
    one = ca.Function("human_capsule_velocities", [q, qdot], [ca.jtimes(P, q, qdot)])
    block = one.map(BLOCK)
    return compiled_or_interpreted(block) if compiled else block


class CapsuleVelocities:
    """End-point velocities of the capsules for blocks of instants, one generated call a
    block.

    Parameters
    ----------
    body : Anthropometry
        The person's segment sizes.
    compiled : bool, optional
        Generated C where gcc is found (the default), else CasADi's virtual machine: the
        same floating-point operations in the same order, so the same bits.
    """

    def __init__(self, body: Anthropometry, compiled: bool = True) -> None:
        fun = _velocity_function(body, bool(compiled))
        self._q = np.zeros((BLOCK, _N_Q))          # column-major (12, BLOCK)
        self._qdot = np.zeros((BLOCK, _N_Q))
        self._out = np.zeros((BLOCK, 2 * _N_C * 3))
        self._fun = fun
        self._lock = threading.Lock()
        self._buf, self._trigger = bind_buffers(fun, (self._q, self._qdot), (self._out,))

    def __call__(self, q: NDArray, qdot: NDArray) -> tuple[NDArray, NDArray]:
        """Velocities ``V0, V1`` (k, 9, 3) (m/s, scene frame) of the axis start and end
        points for coordinates ``q`` (k, 12) (m, rad) moving at ``qdot`` (k, 12)."""
        q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
        if q.ndim != 2 or q.shape[1] != _N_Q or qdot.shape != q.shape:
            raise ValueError(f"q and qdot must both have shape (k, {_N_Q}), got "
                             f"{q.shape} and {qdot.shape}")
        k = q.shape[0]
        out = np.empty((k, 2 * _N_C * 3))
        with self._lock:                           # one set of buffers per instance
            for i in range(0, k, BLOCK):
                m = min(BLOCK, k - i)
                self._q[:m], self._qdot[:m] = q[i:i + m], qdot[i:i + m]
                self._q[m:], self._qdot[m:] = 0.0, 0.0
                self._trigger()
                out[i:i + m] = self._out[:m]
        V = out.reshape(k, 2, _N_C, 3)
        return V[:, 0], V[:, 1]


@cache
def capsule_velocities(body: Anthropometry) -> CapsuleVelocities:
    """The :class:`CapsuleVelocities` of ``body``, built once per process."""
    return CapsuleVelocities(body)
