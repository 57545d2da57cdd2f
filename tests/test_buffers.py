"""toolbox.buffers.bind_buffers: in-place evaluation on the caller's arrays."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from toolbox.buffers import bind_buffers


def test_bound_arrays_are_evaluated_in_place_and_strided_ones_are_refused():
    """The trigger reads the inputs' current values and writes the outputs in place; a
    strided or non-float64 array, which ``reshape(-1)`` would silently copy, is refused.
    Sabotage: the contiguity check removed, the strided input is bound to a copy and
    the refusal is not raised (seen)."""
    x = ca.SX.sym("x", 2, 3)
    fun = ca.Function("f", [x], [2 * x, ca.sum1(ca.sum2(x))])
    inp, out, total = np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(1)
    _buf, trigger = bind_buffers(fun, (inp,), (out, total))
    inp[:] = np.arange(6.0).reshape(3, 2)
    trigger()
    np.testing.assert_array_equal(out, 2 * inp)
    assert total[0] == 15.0
    with pytest.raises(ValueError, match="C-contiguous float64"):
        bind_buffers(fun, (np.zeros((2, 6))[:, ::2],), (out, total))
    with pytest.raises(ValueError, match="C-contiguous float64"):
        bind_buffers(fun, (np.zeros(6, dtype=np.float32),), (out, total))
