"""Quadratic MPC costs: tracking, terminal, binary weights, switching (chattering) penalty."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import DimensionError, ModelError
from .affine import as_column


def weight_matrix(weight, n: int, what: str) -> np.ndarray:
    """A symmetric PSD weight from a scalar, a diagonal vector or a matrix."""
    W = np.asarray(weight, float)
    if W.ndim == 0:
        W = W * np.eye(n)
    elif W.ndim == 1:
        if W.size != n:
            raise DimensionError(f"{what}: diagonal weight needs {n} entries, got {W.size}")
        W = np.diag(W)
    if W.shape != (n, n):
        raise DimensionError(f"{what}: weight must be {n}x{n}, got {W.shape}")
    if not np.allclose(W, W.T):
        raise ModelError(f"{what}: weight matrix must be symmetric")
    if np.linalg.eigvalsh(W).min() < -1e-12 * max(1.0, np.abs(W).max()):
        raise ModelError(f"{what}: weight matrix must be positive semidefinite (a negative "
                         "weight makes the MIQP nonconvex)")
    return W


def _weighted_error(expr, weight, ref, what: str) -> ca.SX:
    """``(expr - ref)' W (expr - ref)`` with a scalar reference broadcast."""
    e = as_column(expr, f"{what} term")
    r = as_column(ref, f"{what} reference")
    if r.numel() == 1 and e.numel() > 1:
        r = ca.repmat(r, e.numel(), 1)
    if r.numel() != e.numel():
        raise DimensionError(f"{what} reference has {r.numel()} entries for an expression "
                             f"of {e.numel()}")
    W = weight_matrix(weight, e.numel(), f"{what} weight")
    return ca.bilin(ca.DM(W), e - r, e - r)


@dataclass(frozen=True)
class Switching:
    """Penalty ``weight * (d_k - d_{k+1})^2`` on consecutive values of a binary.

    With ``include_previous`` the first stage is compared with the value applied at the
    previous control step (a closed-loop anti-chattering term).
    """

    binary: ca.SX
    weight: float
    include_previous: bool = True


@dataclass
class Cost:
    """Sum over stages k = 0..N-1 of stage terms, plus terminal terms at k = N.

    Every term is an SX expression of the system's symbols, quadratic (convex) in states
    and decision variables; parameters may appear anywhere (references, known sequences).
    """

    stage: list[ca.SX] = field(default_factory=list)
    terminal: list[ca.SX] = field(default_factory=list)
    switching: list[Switching] = field(default_factory=list)

    def track(self, expr, weight, ref=0.0, terminal_weight=None) -> Cost:
        """Add ``||expr - ref||^2_W`` at every stage (and at N with ``terminal_weight``)."""
        self.stage.append(_weighted_error(expr, weight, ref, "tracking"))
        if terminal_weight is not None:
            self.terminal_track(expr, terminal_weight, ref)
        return self

    def terminal_track(self, expr, weight, ref=0.0) -> Cost:
        """Add ``||expr - ref||^2_W`` at the terminal stage N (states and parameters)."""
        self.terminal.append(_weighted_error(expr, weight, ref, "terminal"))
        return self

    def linear(self, expr, weight) -> Cost:
        """Add ``weight' expr`` at every stage (e.g. a price on a binary)."""
        e = as_column(expr, "linear term")
        w = np.asarray(weight, float).reshape(-1)
        if w.size == 1:
            w = np.full(e.numel(), w[0])
        if w.size != e.numel():
            raise DimensionError(f"linear weight needs {e.numel()} entries, got {w.size}")
        self.stage.append(ca.dot(ca.DM(w), e))
        return self

    def add_stage(self, expr) -> Cost:
        """Add any convex quadratic SX expression at every stage."""
        self.stage.append(as_column(expr, "stage cost"))
        return self

    def add_terminal(self, expr) -> Cost:
        """Add any convex quadratic SX expression at the terminal stage."""
        self.terminal.append(as_column(expr, "terminal cost"))
        return self

    def switch_penalty(self, binary, weight: float = 1.0, include_previous: bool = True) -> Cost:
        """Penalise changes of a binary between consecutive stages (chattering term)."""
        b = as_column(binary, "switching binary")
        if not weight >= 0:
            raise ModelError(f"switching weight must be >= 0, got {weight}")
        for i in range(b.numel()):
            self.switching.append(Switching(b[i], float(weight), include_previous))
        return self

    def stage_expr(self) -> ca.SX:
        """Sum of the stage terms."""
        return sum((ca.sum1(t) for t in self.stage), ca.SX(0))

    def terminal_expr(self) -> ca.SX:
        """Sum of the terminal terms."""
        return sum((ca.sum1(t) for t in self.terminal), ca.SX(0))
