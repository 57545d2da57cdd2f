"""Declared variables of a hybrid system: states, inputs, binaries, auxiliaries, parameters."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import DimensionError, ModelError


class Kind(enum.Enum):
    """Role of a declared variable."""

    STATE = "state"
    INPUT = "input"                  # continuous decision input
    BINARY = "binary"                # binary decision input (a mode switch)
    AUX_BINARY = "aux_binary"        # binary defined by an indicator or a PWA region
    AUX = "aux"                      # continuous auxiliary (product variables z, user aux)
    TERMINAL_AUX = "terminal_aux"    # continuous auxiliary of the terminal stage N only
    PARAMETER = "parameter"          # known, time-varying data


DECISION_KINDS = (Kind.INPUT, Kind.BINARY, Kind.AUX_BINARY, Kind.AUX)
BINARY_KINDS = (Kind.BINARY, Kind.AUX_BINARY)


@dataclass(frozen=True)
class Var:
    """A named block of scalar symbols with elementwise bounds.

    Attributes
    ----------
    name : str
        Name given by the user (unique within the system).
    sym : casadi.SX
        Column (or, for parameters, matrix) of pure symbols.
    lb, ub : numpy.ndarray
        Elementwise bounds, flattened column-major (``-inf``/``inf`` when unbounded).
    kind : Kind
        Role in the system.
    origin : str
        Where it came from (``"declared"``, ``"product z = d * (...)"``, ...).
    unit : str
        Physical unit for labels and figures (``"degC"``, ``"m/s"``; empty when not given).
    """

    name: str
    sym: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    kind: Kind
    origin: str = "declared"
    unit: str = ""

    @cached_property
    def size(self) -> int:
        """Number of scalar entries (cached: the symbol of a frozen ``Var`` never
        changes, and the per-step parameter path asks for it)."""
        return int(self.sym.numel())

    @cached_property
    def shape(self) -> tuple[int, int]:
        """Shape of the symbol (rows, cols)."""
        return (int(self.sym.size1()), int(self.sym.size2()))

    def label(self, i: int) -> str:
        """Name of scalar entry ``i``."""
        return self.name if self.size == 1 else f"{self.name}[{i}]"


def as_bounds(name: str, value, size: int, default: float) -> np.ndarray:
    """Broadcast a bound given by the user to a float array of ``size`` entries."""
    if value is None:
        return np.full(size, default)
    arr = np.asarray(value, dtype=float).reshape(-1, order="F")
    if arr.size == 1:
        return np.full(size, float(arr[0]))
    if arr.size != size:
        raise DimensionError(f"bound of '{name}' must be a scalar or have {size} entries, "
                             f"got {arr.size}")
    return arr.copy()


def check_bounds(name: str, lb: np.ndarray, ub: np.ndarray) -> None:
    """Raise :class:`ModelError` for NaN bounds or lb > ub."""
    if np.any(np.isnan(lb)) or np.any(np.isnan(ub)):
        raise ModelError(f"bounds of '{name}' contain NaN; give numbers or +-inf")
    bad = np.flatnonzero(lb > ub)
    if bad.size:
        i = int(bad[0])
        raise ModelError(f"'{name}': lower bound {lb[i]} exceeds upper bound {ub[i]} at entry "
                         f"{i}; swap or correct them")
