"""Piecewise-affine maps over polyhedral regions, lowered to binaries and products."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import DimensionError, ModelError
from .logic import ExactlyOne, Lit
from .variables import Kind


@dataclass(frozen=True)
class PWARegion:
    """One piece ``{H x + G u <= h}`` with the affine map ``A x + B u + f``.

    Shapes: H (r, nx), h (r,), G (r, nu) or None, A (ny, nx), B (ny, nu) or None, f (ny,).
    """

    H: np.ndarray
    h: np.ndarray
    A: np.ndarray
    B: np.ndarray | None = None
    f: np.ndarray | None = None
    G: np.ndarray | None = None


def _mat(M, rows: int | None, cols: int, what: str) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, float))
    if M.shape[1] != cols or (rows is not None and M.shape[0] != rows):
        raise DimensionError(f"{what}: expected shape ({rows if rows else 'r'}, {cols}), "
                             f"got {M.shape}")
    return M


def pwa(sys, regions: list[PWARegion], x: ca.SX, u: ca.SX | None = None, *,
        name: str = "pwa", eps: float = 0.0) -> ca.SX:
    """Declare ``y = A_i x + B_i u + f_i`` if ``(x, u)`` is in region ``i``.

    One auxiliary binary per region, exactly one active at each stage, the implication
    [delta_i = 1] -> [H_i x + G_i u <= h_i] and the products delta_i * (A_i x + B_i u + f_i).
    Regions may share boundaries (closed pieces); on a shared boundary either map is
    admissible.  ``eps`` tightens every region row to ``<= h - eps`` if strictness matters.

    Returns
    -------
    casadi.SX
        The expression y, to use in dynamics or constraints.
    """
    if not regions:
        raise ModelError("pwa needs at least one region")
    nx = x.numel()
    nu = 0 if u is None else u.numel()
    ny = None
    pieces = []
    for i, reg in enumerate(regions):
        A = _mat(reg.A, ny, nx, f"region {i} A")
        ny = A.shape[0]
        B = _mat(reg.B, ny, nu, f"region {i} B") if nu else None
        f = np.zeros(ny) if reg.f is None else np.asarray(reg.f, float).reshape(-1)
        if f.size != ny:
            raise DimensionError(f"region {i} f must have {ny} entries, got {f.size}")
        H = _mat(reg.H, None, nx, f"region {i} H")
        h = np.asarray(reg.h, float).reshape(-1)
        if h.size != H.shape[0]:
            raise DimensionError(f"region {i} h must have {H.shape[0]} entries, got {h.size}")
        lhs = ca.mtimes(ca.DM(H), x) - ca.DM(h - eps)
        if reg.G is not None:
            if not nu:
                raise ModelError(f"region {i} has G but no input u was given to pwa()")
            lhs = lhs + ca.mtimes(ca.DM(_mat(reg.G, H.shape[0], nu, f"region {i} G")), u)
        affine = ca.mtimes(ca.DM(A), x) + ca.DM(f)
        if nu:
            affine = affine + ca.mtimes(ca.DM(B), u)
        pieces.append((lhs, affine))
    deltas = []
    for i, (lhs, _) in enumerate(pieces):
        d = sys._add(f"{name}_d{i}", 1, 0.0, 1.0, Kind.AUX_BINARY, origin=f"pwa region {i}")
        deltas.append(d)
        sys.indicator(lhs, 0.0, binary=d, mode="implies", eps=0.0, name=f"{name}_region{i}")
    sys.add_logic(ExactlyOne(*[Lit(d) for d in deltas]), name=f"{name}_one_region")
    # the rule that picks the region is declared before the products that use its binaries
    sys.evaluation.append(("pwa", [f"{name}_d{i}" for i in range(len(pieces))],
                           [lhs for lhs, _ in pieces]))
    terms = [sys.product(d, affine, name=f"{name}_z{i}")
             for i, (d, (_, affine)) in enumerate(zip(deltas, pieces, strict=True))]
    return sum(terms[1:], terms[0])
