"""Status and solution of one MIQP solve."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


class Status(enum.Enum):
    """Outcome of a solve.

    ``TIME_LIMIT_FEASIBLE`` carries an incumbent (a feasible, maybe suboptimal point);
    ``TIME_LIMIT_NO_INCUMBENT`` carries none.
    """

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    TIME_LIMIT_FEASIBLE = "time_limit_feasible"
    TIME_LIMIT_NO_INCUMBENT = "time_limit_no_incumbent"
    SOLVER_ERROR = "solver_error"

    @property
    def has_solution(self) -> bool:
        """True when the solution holds a feasible point."""
        return self in (Status.OPTIMAL, Status.TIME_LIMIT_FEASIBLE)


@dataclass(frozen=True)
class Solution:
    """Result of solving an MIQP (and, after inversion, of a hybrid MPC problem).

    Attributes
    ----------
    status : Status
        Outcome of the solve.
    cost : float
        Objective value ``0.5 x'Hx + f'x + c`` at ``x`` (``inf`` without a solution).
    x : numpy.ndarray
        All MIQP variables, in the MIQP's order (empty without a solution).
    variables : Mapping[str, numpy.ndarray]
        Named blocks of ``x`` (filled by the reduction chain's ``invert``).
    modes : numpy.ndarray
        Binary values, shape (stages, binaries per stage), rounded to 0/1.
    solve_time_s : float
        Wall-clock time of the backend call, s.
    nodes : int
        Branch-and-bound nodes, or QPs solved by enumeration.
    backend : str
        Name of the backend that produced it.
    message : str
        Free text from the backend (why it stopped, what to try).
    """

    status: Status
    cost: float = float("inf")
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    variables: Mapping[str, np.ndarray] = field(default_factory=dict)
    modes: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    solve_time_s: float = 0.0
    nodes: int = 0
    backend: str = ""
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when a feasible point is available."""
        return self.status.has_solution

    def to_dict(self) -> dict:
        """JSON-ready summary (lists instead of arrays)."""
        return {
            "status": self.status.value,
            "cost": float(self.cost) if np.isfinite(self.cost) else None,
            "variables": {k: np.asarray(v).tolist() for k, v in self.variables.items()},
            "modes": np.asarray(self.modes).tolist(),
            "solve_time_s": self.solve_time_s,
            "nodes": self.nodes,
            "backend": self.backend,
            "message": self.message,
        }
