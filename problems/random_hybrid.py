"""Seeded random small hybrid MPC problems: products, indicators, logic, switching.

Used by the test suite (agreement of every backend and formulation) and benchmarks.
Each problem has 2 states in [-5, 5], one input in [-1, 1], two binary inputs, one
indicator binary, a product of a binary with an affine expression, a logic rule, a
switching penalty and, for some seeds, a terminal target box that may be unreachable.
"""

from __future__ import annotations

import numpy as np

from toolbox.hybrid import Cost, HybridSystem, Implies, Not, Or
from toolbox.problem_file import Option, Problem, floats

OPTIONS = {
    "seed": Option(0, int, "random seed"),
    "horizon": Option(3, int, "prediction horizon N"),
    "x0": Option("", lambda s: floats(s) if s else None, "initial state (random if empty)"),
    "steps": Option(10, int, "closed-loop steps"),
}


def build(seed: int = 0, horizon: int = 3, x0=None, steps: int = 10,
          target: bool | None = None) -> Problem:
    """A random problem; ``target`` forces (or forbids) the terminal target box."""
    rng = np.random.default_rng(seed)
    sys = HybridSystem(f"random_{seed}")
    x = sys.state("x", 2, lb=-5, ub=5)
    u = sys.input("u", 1, lb=-1, ub=1)
    d = sys.binary("d", 2)
    A = 0.9 * _stable(rng)
    B = rng.uniform(-1, 1, (2, 1))
    C = 0.3 * rng.uniform(-1, 1, (2, 2))
    D = rng.uniform(-1, 1, (2, 1))
    e = rng.uniform(-0.5, 0.5, 2)
    a = rng.uniform(-1, 1, 2)
    # indicator: delta = [a'x <= 0]; it switches an offset on
    delta = sys.indicator(a.reshape(1, -1) @ x, 0.0, name="delta")
    z = sys.product(d[0], C @ x + D @ u, name="z")
    w = sys.product(delta, 0.2 * x, name="w")
    sys.set_dynamics(x, A @ x + B @ u + z + d[1] * e - w)
    sys.add_logic(Implies(d[0], Not(d[1])), name="not_both")
    sys.add_logic(Or(Not(delta), Not(d[1])), name="no_offset_in_region")
    Q = _psd(rng, 2)
    cost = Cost().track(x, Q, terminal_weight=2 * Q).track(u, rng.uniform(0.1, 1.0))
    cost.linear(d, rng.uniform(0.0, 0.3, 2))
    cost.switch_penalty(d, weight=float(rng.uniform(0.0, 0.5)))
    use_target = rng.random() < 0.35 if target is None else target
    if use_target:
        c = rng.uniform(-3, 3, 2)
        r = rng.uniform(0.2, 1.5)
        sys.constraint(x, c - r, c + r, name="target", terminal=True)
    x0v = rng.uniform(-4, 4, 2) if x0 is None else np.asarray(x0, float)
    return Problem(sys, cost, int(horizon), x0v, {}, int(steps), name=f"random_{seed}")


def _stable(rng: np.random.Generator) -> np.ndarray:
    M = rng.uniform(-1, 1, (2, 2))
    return M / max(1.0, np.max(np.abs(np.linalg.eigvals(M))))


def _psd(rng: np.random.Generator, n: int) -> np.ndarray:
    L = rng.uniform(-1, 1, (n, n))
    return L @ L.T + 0.1 * np.eye(n)
