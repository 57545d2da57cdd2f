"""Building :class:`~toolbox.solution.Solution` objects cheaply (no heavy imports: the
registry uses it too).

``Solution`` is a frozen dataclass, whose ``__init__`` sets every field through
``object.__setattr__``; on the real-time path that costs a few microseconds per solve.
The helpers below fill the instance's ``__dict__`` directly, which gives the same object
as long as ``Solution`` stays a plain dataclass with these fields (checked at import;
otherwise they fall back to the constructor and :func:`dataclasses.replace`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..solution import Certificate, Solution, Status


def _plain_dataclass(cls: type) -> bool:
    """True when instances of the dataclass ``cls`` are fully described by their
    ``__dict__`` (no ``__post_init__``, no slots), so :func:`new_solution` may fill it."""
    return (dataclasses.is_dataclass(cls) and not hasattr(cls, "__post_init__")
            and "__slots__" not in cls.__dict__)


_SOLUTION_FIELDS = frozenset(f.name for f in dataclasses.fields(Solution))
_FAST_SOLUTION = _plain_dataclass(Solution) and _SOLUTION_FIELDS == {
    "status", "cost", "x", "variables", "modes", "solve_time_s", "nodes", "backend",
    "message", "certificate"}


def new_solution(status: Status, cost: float, x: np.ndarray, modes: np.ndarray,
                 nodes: int, backend: str, message: str,
                 certificate: Certificate | None = None) -> Solution:
    """``Solution(status, cost, x, {}, modes, 0.0, nodes, backend, message, certificate)``
    without the frozen dataclass's per-field ``object.__setattr__`` (a few microseconds
    per solve)."""
    if not _FAST_SOLUTION:                 # pragma: no cover - Solution changed shape
        return Solution(status, cost=cost, x=x, modes=modes, nodes=nodes, backend=backend,
                        message=message, certificate=certificate)
    sol = object.__new__(Solution)
    sol.__dict__.update(status=status, cost=cost, x=x, variables={}, modes=modes,
                        solve_time_s=0.0, nodes=nodes, backend=backend, message=message,
                        certificate=certificate)
    return sol


_CERTIFICATE_FIELDS = frozenset(f.name for f in dataclasses.fields(Certificate))
_FAST_CERTIFICATE = _plain_dataclass(Certificate) and _CERTIFICATE_FIELDS == {
    "primal_residual", "integrality", "leaf_gap", "search", "evidence", "corrected",
    "time_s"}


def new_certificate(primal_residual: float, integrality: float, leaf_gap: float,
                    search: str, evidence: str) -> Certificate:
    """``Certificate(primal_residual, integrality, leaf_gap, search, evidence)`` without
    the frozen dataclass's per-field set-up."""
    if not _FAST_CERTIFICATE:              # pragma: no cover - Certificate changed shape
        return Certificate(primal_residual, integrality, leaf_gap, search, evidence)
    cert = object.__new__(Certificate)
    cert.__dict__.update(primal_residual=primal_residual, integrality=integrality,
                         leaf_gap=leaf_gap, search=search, evidence=evidence, corrected="",
                         time_s=0.0)
    return cert


def with_timing(sol: Solution, solve_time_s: float, backend: str) -> Solution:
    """``dataclasses.replace(sol, solve_time_s=..., backend=...)``, cheaper."""
    if not _FAST_SOLUTION or type(sol) is not Solution:   # pragma: no cover
        return dataclasses.replace(sol, solve_time_s=solve_time_s, backend=backend)
    new = object.__new__(Solution)
    fields = new.__dict__
    fields.update(sol.__dict__)
    fields["solve_time_s"], fields["backend"] = solve_time_s, backend
    return new


def _fields_of(cls: type) -> frozenset[str] | None:
    """The field names of ``cls`` if :func:`evolve` may copy its instances' ``__dict__``."""
    if not _plain_dataclass(cls):          # pragma: no cover - changed shape
        return None
    return frozenset(f.name for f in dataclasses.fields(cls))


_EVOLVE = {cls: _fields_of(cls) for cls in (Solution, Certificate)}


def evolve(obj, **changes):
    """``dataclasses.replace(obj, **changes)`` for a :class:`Solution` or
    :class:`Certificate`, without the frozen dataclass's per-field set-up."""
    names = _EVOLVE.get(type(obj))
    if names is None or not names.issuperset(changes):
        return dataclasses.replace(obj, **changes)
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new
