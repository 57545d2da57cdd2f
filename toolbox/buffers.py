"""Evaluation of a CasADi function in place, on numpy arrays held by the caller.

CasADi's buffer interface (``Function.buffer()``) evaluates a function on memory bound
once, with no conversion per call: the hot paths of the toolbox and of its instances
(the MIQP data, the state trajectories, capsule distances, robot and human kinematics,
the audit) all bind their arrays the same way, here.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

__all__ = ["bind_buffers"]


def bind_buffers(fun: ca.Function, inputs: Sequence[np.ndarray],
                 outputs: Sequence[np.ndarray]) -> tuple[object, object]:
    """Bind ``inputs`` and ``outputs`` (C-contiguous float64 arrays, one per argument
    and result of ``fun``, each holding its matrix column-major in its flat order) to
    ``fun``'s evaluation buffer.

    Returns
    -------
    buffer, trigger
        Calling ``trigger()`` evaluates ``fun`` from the inputs' current values into the
        outputs.  Keep ``buffer`` and ``fun`` alive as long as ``trigger`` is used.
    """
    for arr in (*inputs, *outputs):
        # a copy (reshape of a strided array) would be bound instead: refuse it
        if arr.dtype != np.float64 or not arr.flags.c_contiguous:
            raise ValueError(f"bind_buffers needs C-contiguous float64 arrays, got "
                             f"{arr.dtype} with strides {arr.strides}")
    buf, trigger = fun.buffer()
    for k, arr in enumerate(inputs):
        buf.set_arg(k, memoryview(arr.reshape(-1)))
    for k, arr in enumerate(outputs):
        buf.set_res(k, memoryview(arr.reshape(-1)))
    return buf, trigger
