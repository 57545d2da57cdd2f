"""The piecewise-affine example of Bemporad and Morari (Automatica 35, 1999).

    x+ = 0.8 [cos a, -sin a; sin a, cos a] x + [0; 1] u,   a = pi/3 if x1 >= 0 else -pi/3

with |u| <= 1, x in [-10, 10]^2 and J = sum_{k=0}^{N-1} (x_k' Q x_k + u_k' R u_k) + x_N' P x_N,
Q = R = P = I.  Known optima from x0 = [1, 0]: N = 3 gives J = 1.50111586 and
u0 = -0.40532483; N = 5 gives J = 1.50477305.

The two regions are closed and share the boundary x1 = 0 (``eps = 0``): there the MPC may
use either map, and the exact plant step uses the first (x1 >= 0), as in the definition.
A margin ``eps > 0`` (x1 <= -eps for the second region) leaves the gap -eps < x1 < 0 in
no region, and a closed loop converging to the origin falls into it: with eps = 1e-6,
``hmpc simulate bemporad_morari --steps 20`` got there at step 14, where the MPC has no
feasible point and the plant no map.
"""

from __future__ import annotations

import numpy as np

from toolbox.hybrid import Cost, HybridSystem, PWARegion
from toolbox.problem_file import Option, Problem, floats

OPTIONS = {
    "horizon": Option(3, int, "prediction horizon N"),
    "x0": Option("1,0", floats, "initial state x1,x2"),
    "steps": Option(20, int, "closed-loop steps for simulate"),
    "eps": Option(0.0, float, "margin of the strict region x1 < 0 (x1 <= -eps); with eps > 0 "
                              "a closed loop that reaches -eps < x1 < 0 has no region"),
}


def rotation(a: float) -> np.ndarray:
    """0.8 times the rotation by angle a (rad)."""
    return 0.8 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def system(eps: float = 0.0) -> HybridSystem:
    """The PWA system as a hybrid declaration (two regions, one binary each)."""
    sys = HybridSystem("bemporad_morari")
    x = sys.state("x", 2, lb=-10, ub=10)
    u = sys.input("u", 1, lb=-1, ub=1)
    B = np.array([[0.0], [1.0]])
    regions = [
        PWARegion(H=[[-1.0, 0.0]], h=[0.0], A=rotation(np.pi / 3), B=B),    # x1 >= 0
        PWARegion(H=[[1.0, 0.0]], h=[-eps], A=rotation(-np.pi / 3), B=B),   # x1 <= -eps
    ]
    sys.set_dynamics(x, sys.pwa(regions, x, u, name="region"))
    return sys


def cost(sys: HybridSystem) -> Cost:
    """Q = R = P = I, the k = 0 state term included."""
    x, u = sys.variables["x"].sym, sys.variables["u"].sym
    return Cost().track(x, np.eye(2), terminal_weight=np.eye(2)).track(u, np.eye(1))


def build(horizon: int = 3, x0="1,0", steps: int = 20, eps: float = 0.0) -> Problem:
    """The problem with its options."""
    sys = system(eps)
    return Problem(sys, cost(sys), int(horizon), floats(x0), {}, int(steps),
                   name="bemporad_morari")
