"""The compiled per-step MIQP path (``compiled=True``: the data function as compiled C, the
presolve in C) against the Python path it replaces (the reference, ``compiled=False``).

* the same MIQPs, array for array, on BM99 (both formulations), the bank's switched
  system and the recorded manipulator steps (main problem and recovery);
* the same closed loop: the same commands step by step with ``cbnb`` over the compiled
  path as with ``daqp`` over the Python one;
* the C presolve against :func:`toolbox.reductions.presolve.presolve` on random rows
  (singletons on binaries and continuous variables, implied rows, infinite bounds);
* without a C compiler: ``compiled=True`` is refused naming the fix, ``"auto"`` keeps the
  Python path and logs why.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from benchmarks.bank_instances import _Switched, switched_cost, switched_system
from problems import bemporad_morari
from toolbox.backends import available_backends, backend_status
from toolbox.backends import native as _native
from toolbox.errors import ModelError
from toolbox.miqp import MIQP
from toolbox.mpc import HybridMPC
from toolbox.reductions import CompiledMIQP
from toolbox.reductions.presolve import presolve

pytestmark = pytest.mark.skipif("cbnb" not in available_backends(),
                                reason=f"no compiled path: {backend_status()['cbnb'][1]}")

FIELDS = ("H", "f", "A", "lbA", "ubA", "lbx", "ubx", "binary", "binary_stage")


def assert_same_miqp(a: MIQP, b: MIQP) -> None:
    """Equal arrays (the C does the Python's arithmetic, in the same order)."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-13, err_msg=name)
    assert a.c == pytest.approx(b.c, rel=1e-13, abs=1e-13)
    assert a.labels == b.labels and a.binary_names == b.binary_names
    assert np.array_equal(rows_of(a), rows_of(b))


def rows_of(q: MIQP) -> np.ndarray:
    """The unrolled problem's index of every row (presolve records them when it drops
    any; none recorded: all rows, in order)."""
    rows = (q.meta or {}).get("rows")
    return np.arange(q.m) if rows is None else np.asarray(rows)


@pytest.mark.parametrize("formulation", ["condensed", "sparse"])
@pytest.mark.parametrize("presolve_", [True, False])
def test_bm99_same_miqps(formulation, presolve_):
    s = bemporad_morari.system()
    ref = HybridMPC(s, bemporad_morari.cost(s), 3, formulation=formulation,
                    presolve=presolve_)
    fast = HybridMPC(s, bemporad_morari.cost(s), 3, formulation=formulation,
                     presolve=presolve_, compiled=True)
    assert isinstance(fast.chain.problem, CompiledMIQP)
    for x0 in ([1.0, 0.0], [0.0, 4.0], [-6.0, -4.0], [10.0, 10.0], [2.5, -1.0]):
        assert_same_miqp(fast.miqp(np.array(x0)), ref.miqp(np.array(x0)))


def switched_mpcs(horizon: int, **options):
    s = switched_system()
    return (HybridMPC(s, switched_cost(s), horizon, **options),
            HybridMPC(s, switched_cost(s), horizon, compiled=True, **options))


def test_switched_same_miqps():
    ref, fast = switched_mpcs(4)
    for seed in range(12):
        x0, params = _Switched._draw(seed)
        assert_same_miqp(fast.miqp(x0, params), ref.miqp(x0, params))


def test_switched_closed_loop_same_commands():
    """cbnb over the compiled path against daqp over the Python path: the same input at
    every step of a closed loop (the same optimum, so the same warm starts after)."""
    ref, fast = switched_mpcs(4)
    ref.backend, fast.backend = "daqp", "cbnb"
    x_ref = x_fast = np.array([1.2, -0.9, 0.3, 0.4])
    _, params = _Switched._draw(3)
    model = switched_system()
    ok = 0
    for _ in range(25):
        params = dict(params, q_now=x_ref[:2])
        u_ref, s_ref = ref.step(x_ref, params)
        u_fast, s_fast = fast.step(x_fast, params)
        assert s_ref.status is s_fast.status
        if not s_ref.ok:
            break
        ok += 1
        assert s_fast.cost == pytest.approx(s_ref.cost, rel=1e-7, abs=1e-9)
        np.testing.assert_allclose(u_fast, u_ref, atol=1e-6)
        x_ref = x_fast = _next_state(model, x_ref, s_ref)
    assert ok >= 10


def test_a_fresh_copy_carries_nothing_over():
    """``HybridMPC.fresh`` (the sweep's models built once per worker): a copy of a
    controller that has stepped answers as a newly built one, and the original keeps its
    memory.  Sabotage: let fresh() keep ``_prev`` and ``_warm`` (the first assertion
    fails; seen)."""
    _, used = switched_mpcs(4, backend="cbnb")
    _, params = _Switched._draw(3)
    x = np.array([1.2, -0.9, 0.3, 0.4])
    params = dict(params, q_now=x[:2])
    for _ in range(3):
        assert used.step(x, params)[1].ok
    kept = used.memory
    assert kept[1] is not None
    copy = used.fresh()
    assert copy.memory[0] is None and copy.memory[1] is None and copy._solver_memory is None
    assert used.memory[1] is kept[1] and used._solver_memory is not None
    _, new = switched_mpcs(4, backend="cbnb")
    x1 = np.array([1.0, -0.7, 0.2, 0.3])
    for _ in range(3):
        (u_copy, s_copy), (u_new, s_new) = copy.step(x1, params), new.step(x1, params)
        assert s_copy.status is s_new.status and s_copy.cost == s_new.cost
        np.testing.assert_array_equal(u_copy, u_new)
        np.testing.assert_array_equal(copy.memory[1], new.memory[1])


def _same_solution(a, b) -> None:
    """Equal answers, bit for bit (the timing aside)."""
    assert a.status is b.status and a.message == b.message and a.nodes == b.nodes
    assert a.cost == b.cost or (np.isnan(a.cost) and np.isnan(b.cost))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.modes, b.modes)
    ca, cb = a.certificate, b.certificate
    assert (ca is None) == (cb is None)
    if ca is not None:
        assert (ca.search, ca.evidence, ca.corrected) == (cb.search, cb.evidence, cb.corrected)
        for name in ("primal_residual", "integrality", "leaf_gap"):
            np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name))


@pytest.mark.parametrize("presolve_", [True, False])
def test_held_buffers_give_the_copies_answers(presolve_):
    """The compiled path hands ``cbnb`` its buffers (read-only views with their
    addresses, ``CompiledMIQP.held``) instead of copies: the same MIQP and the same
    answer; a held MIQP whose arrays were replaced (``MIQP.evolve``) is loaded as the
    new arrays, not as the buffers.  Sabotage: ``HeldArrays.owns`` answering True for
    any MIQP that carries the record (the evolved problem is solved as the buffers';
    fails, seen)."""
    from toolbox.backends import solve
    from toolbox.backends.cbnb import Memory

    _, fast = switched_mpcs(4, presolve=presolve_)
    numeric = fast.chain.problem
    for seed in range(8):
        x0, params = _Switched._draw(seed)
        pvec = fast.parameter_vector(x0, params)
        copy = numeric(pvec)
        held = numeric.held(pvec)
        assert_same_miqp(held, copy)
        assert not held.H.flags.writeable and not held.A.flags.writeable
        assert held.meta["held"].owns(held) and not held.meta["held"].owns(copy)
        mem_a, mem_b = Memory(), Memory()
        _same_solution(solve(held, "cbnb", memory=mem_a), solve(copy, "cbnb", memory=mem_b))
        moved = held.evolve(f=held.f + 3.0 * (seed + 1), lbA=held.lbA - 0.5)
        assert not moved.meta["held"].owns(moved)
        ref = moved.evolve(H=moved.H.copy(), f=moved.f.copy(), A=moved.A.copy(),
                           lbA=moved.lbA.copy(), ubA=moved.ubA.copy(), lbx=moved.lbx.copy(),
                           ubx=moved.ubx.copy(),
                           meta={k: v for k, v in moved.meta.items() if k != "held"})
        _same_solution(solve(moved, "cbnb", memory=mem_a), solve(ref, "cbnb", memory=mem_b))


def test_solve_takes_the_held_path_only_for_cbnb():
    """``HybridMPC.solve`` hands the held buffers to a backend that declares
    ``held_arrays`` (cbnb) and copies to every other, with the same answers as
    ``miqp()``'s copies."""
    from toolbox import backends

    _, fast = switched_mpcs(4)
    numeric = fast.chain.problem
    x0, params = _Switched._draw(2)
    pvec = fast.parameter_vector(x0, params)
    assert "held" in fast._step_miqp(pvec, "cbnb").meta
    assert "held" not in fast._step_miqp(pvec, "daqp").meta
    assert [n for n, info in backends.BACKENDS.items() if info.held_arrays] == ["cbnb"]
    a = fast.solve(x0, params, backend="cbnb")
    b = backends.solve(numeric(pvec), "cbnb")
    assert a.status is b.status and a.cost == b.cost
    np.testing.assert_array_equal(a.x, b.x)


def _next_state(model, x, sol) -> np.ndarray:
    """The first predicted state of the solution (the model is exact here)."""
    tr = sol.variables
    return np.concatenate([np.asarray(tr["q"])[1], np.asarray(tr["qd"])[1]])


@pytest.fixture(scope="module")
def manipulator_steps(yumi, paper):
    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run

    rec, _ = record_run(yumi, paper, t_max=4.0)
    return HybridController(yumi), rec


@pytest.mark.parametrize("which", ["mpc", "recovery"])
def test_manipulator_same_miqps(manipulator_steps, which):
    ctrl, rec = manipulator_steps
    ref = getattr(ctrl, which)
    fast = HybridMPC(ref.system, ref.cost, ref.horizon, compiled=True)
    steps = rec.step if which == "mpc" else rec.recovery
    assert len(steps) >= 3
    for x0, p, prev in steps[::3]:
        assert_same_miqp(fast.miqp(x0, p, previous=prev), ref.miqp(x0, p, previous=prev))


def test_the_manipulator_setting_compiles_both_miqps(yumi):
    """``ControllerConfig(compiled=True)`` (``--set compiled=true``) builds the hybrid's
    main and recovery MIQPs through compiled code, and only then."""
    from problems.manipulator import ControllerConfig
    from problems.manipulator.controllers import HybridController

    fast = HybridController(yumi, ControllerConfig(compiled=True, backend="cbnb"))
    plain = HybridController(yumi, ControllerConfig())
    assert isinstance(fast.mpc._numeric, CompiledMIQP)
    assert isinstance(fast.recovery._numeric, CompiledMIQP)
    assert not isinstance(plain.mpc._numeric, CompiledMIQP)


# --------------------------------------------------------------------- the C presolve
def random_rows(seed: int) -> MIQP:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 9)), int(rng.integers(1, 12))
    binary = np.sort(rng.choice(n, size=int(rng.integers(0, n)), replace=False))
    A = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.5)
    single = rng.random(m) < 0.35
    for i in np.flatnonzero(single):
        A[i] = 0.0
        A[i, rng.integers(n)] = rng.choice([-2.0, -0.5, 1.0, 3.0])
    lbx, ubx = rng.uniform(-3, -0.5, n), rng.uniform(0.5, 3, n)
    lbx[rng.random(n) < 0.2], ubx[rng.random(n) < 0.2] = -np.inf, np.inf
    lbx[binary], ubx[binary] = 0.0, 1.0
    lbA, ubA = rng.uniform(-6, 0.3, m), rng.uniform(-0.3, 6, m)
    lbA[rng.random(m) < 0.3], ubA[rng.random(m) < 0.3] = -np.inf, np.inf
    return MIQP(H=np.eye(n), f=np.zeros(n), A=A, lbA=np.minimum(lbA, ubA), ubA=ubA,
                lbx=lbx, ubx=ubx, binary=binary)


def c_presolve(q: MIQP):
    lib = _native.library()
    n, m = q.n, q.m
    is_bin = np.zeros(n, np.intc)
    is_bin[q.binary] = 1
    A = np.ascontiguousarray(q.A)
    lbA, ubA = np.ascontiguousarray(q.lbA), np.ascontiguousarray(q.ubA)
    lbx, ubx = np.ascontiguousarray(q.lbx), np.ascontiguousarray(q.ubx)
    out = [np.zeros(n), np.zeros(n), np.zeros(m, np.intc), np.zeros((m, n)), np.zeros(m),
           np.zeros(m)]
    k = lib.hmpc_presolve(n, m, *(a.ctypes.data for a in (A, lbA, ubA, lbx, ubx, is_bin)),
                          *(a.ctypes.data for a in out))
    lo, hi, keep, Ak, lk, uk = out
    return lo, hi, keep[:k], Ak[:k], lk[:k], uk[:k]


def test_c_presolve_equals_python():
    dropped = singletons = 0
    for seed in range(200):
        q = random_rows(seed)
        ref = presolve(q)
        lo, hi, keep, A, lbA, ubA = c_presolve(q)
        np.testing.assert_array_equal(lo, ref.lbx)
        np.testing.assert_array_equal(hi, ref.ubx)
        assert np.array_equal(keep, rows_of(ref)), seed
        np.testing.assert_array_equal(A, ref.A)
        np.testing.assert_array_equal(lbA, ref.lbA)
        np.testing.assert_array_equal(ubA, ref.ubA)
        dropped += q.m - keep.size
        singletons += int(np.any(lo != q.lbx) or np.any(hi != q.ubx))
    assert dropped > 50 and singletons > 20       # both steps did something


# ----------------------------------------------------------------- without a compiler
def test_no_compiler_refused_or_python_with_a_log_line(monkeypatch, caplog):
    monkeypatch.setattr(_native, "_LIB", None)
    monkeypatch.setattr(_native, "compiler", lambda: None)
    s = bemporad_morari.system()
    with pytest.raises(ModelError, match="C compiler.*compiled=False"):
        HybridMPC(s, bemporad_morari.cost(s), 2, compiled="presolve")
    with caplog.at_level(logging.WARNING, logger="toolbox.reductions.compiled"):
        auto = HybridMPC(s, bemporad_morari.cost(s), 2, compiled="auto")
    assert not isinstance(auto.chain.problem, CompiledMIQP)
    assert any("stays on the Python path" in r.getMessage() for r in caplog.records)
    ref = HybridMPC(s, bemporad_morari.cost(s), 2)
    assert_same_miqp(auto.miqp(np.array([1.0, 0.0])), ref.miqp(np.array([1.0, 0.0])))
    with pytest.raises(ModelError, match="compiled must be"):
        HybridMPC(s, bemporad_morari.cost(s), 2, compiled="yes")
