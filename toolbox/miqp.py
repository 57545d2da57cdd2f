"""The numeric MIQP handed to every backend.

    minimize    0.5 x' H x + f' x + c
    subject to  lbA <= A x <= ubA        (a row with lbA == ubA is an equality)
                lbx <=   x <= ubx
                x[i] in {0, 1}           for i in ``binary``

All arrays are dense numpy arrays (the hybrid MPC problems this toolbox targets have tens
to a few hundred variables).  ``H`` is symmetric positive semidefinite; backends that need
strict convexity regularise it themselves and report the cost of the original problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import DimensionError, ModelError, NotBinaryError


@dataclass(frozen=True)
class MIQP:
    """A mixed-integer quadratic program with binary variables.

    Attributes
    ----------
    H, f, c : quadratic cost ``0.5 x'Hx + f'x + c``; H of shape (n, n), f of shape (n,).
    A, lbA, ubA : linear rows ``lbA <= A x <= ubA``; A of shape (m, n).
    lbx, ubx : simple bounds of shape (n,) (``-inf``/``inf`` allowed on continuous ones).
    binary : indices of the binary variables (bounds must be within [0, 1]).
    binary_stage : stage (time step) of each binary, same length as ``binary``; -1 where
        a binary belongs to no stage.  Used to report mode sequences and by enumeration.
    binary_names : name of each binary within its stage (e.g. ``"d1"``).
    labels : a name for each variable (``"u[0][1]"``), for messages and inversion.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lbA: np.ndarray
    ubA: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    binary: np.ndarray
    c: float = 0.0
    binary_stage: np.ndarray | None = None
    binary_names: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        n = int(np.asarray(self.f).size)
        conv = {
            "H": np.asarray(self.H, float).reshape(n, n) if np.size(self.H) == n * n else None,
            "f": np.asarray(self.f, float).reshape(n),
        }
        if conv["H"] is None:
            raise DimensionError(f"MIQP: H must be {n}x{n} to match f of length {n}, "
                                 f"got shape {np.shape(self.H)}")
        A = np.asarray(self.A, float)
        if A.size == 0:
            A = np.zeros((0, n))
        if A.ndim != 2 or A.shape[1] != n:
            raise DimensionError(f"MIQP: A must have {n} columns, got shape {A.shape}")
        m = A.shape[0]
        for name, val, size in (("lbA", self.lbA, m), ("ubA", self.ubA, m),
                                ("lbx", self.lbx, n), ("ubx", self.ubx, n)):
            arr = np.asarray(val, float).reshape(-1)
            if arr.size != size:
                raise DimensionError(f"MIQP: {name} must have length {size}, got {arr.size}")
            conv[name] = arr
        b = np.asarray(self.binary, dtype=int).reshape(-1)
        if b.size and (b.min() < 0 or b.max() >= n):
            raise DimensionError(f"MIQP: binary indices must lie in [0, {n}), got {b}")
        stage = (np.full(b.size, -1, dtype=int) if self.binary_stage is None
                 else np.asarray(self.binary_stage, dtype=int).reshape(-1))
        if stage.size != b.size:
            raise DimensionError("MIQP: binary_stage must have one entry per binary")
        object.__setattr__(self, "A", A)
        for k, v in conv.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "binary", b)
        object.__setattr__(self, "binary_stage", stage)
        object.__setattr__(self, "c", float(self.c))
        if np.any(self.lbx > self.ubx) or np.any(self.lbA > self.ubA):
            pass  # an empty box is infeasibility, reported by the backends as a status
        if self.labels and len(self.labels) != n:
            raise DimensionError(f"MIQP: labels must have {n} entries, got {len(self.labels)}")
        if not np.allclose(self.H, self.H.T, atol=1e-9 * max(1.0, np.abs(self.H).max(initial=0))):
            raise ModelError("MIQP: H must be symmetric; pass 0.5 (H + H') instead")

    @classmethod
    def trusted(cls, **fields) -> MIQP:
        """Build without validation, for data from the toolbox's own parametric functions
        (shapes fixed once at build time; called every control step)."""
        obj = object.__new__(cls)
        values = {"c": 0.0, "binary_stage": None, "binary_names": (), "labels": (),
                  "meta": {}}
        values.update(fields)
        if values["binary_stage"] is None:
            values["binary_stage"] = np.full(values["binary"].size, -1, dtype=int)
        obj.__dict__.update(values)        # a frozen dataclass without slots
        return obj

    def evolve(self, **changes) -> MIQP:
        """A copy with some fields changed, without re-validation (for presolve links,
        which keep shapes consistent by construction)."""
        fields = {k: getattr(self, k) for k in ("H", "f", "A", "lbA", "ubA", "lbx", "ubx",
                                                "binary", "c", "binary_stage", "binary_names",
                                                "labels", "meta")}
        return MIQP.trusted(**{**fields, **changes})

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.f.size

    @property
    def m(self) -> int:
        """Number of linear rows."""
        return self.A.shape[0]

    @property
    def continuous(self) -> np.ndarray:
        """Indices of the continuous variables."""
        mask = np.ones(self.n, bool)
        mask[self.binary] = False
        return np.flatnonzero(mask)

    def label(self, i: int) -> str:
        """Name of variable ``i``."""
        return self.labels[i] if self.labels else f"x[{i}]"

    def check_binaries(self) -> None:
        """Raise :class:`NotBinaryError` unless every binary has bounds within [0, 1]
        (an empty interval, lower above upper, is infeasibility, not an error)."""
        lb, ub = self.lbx[self.binary], self.ubx[self.binary]
        if lb.size == 0 or (lb.min() >= 0.0 and ub.max() <= 1.0):   # (NaN fails both)
            return
        # (lb > ub inside [0, 1], e.g. [0, -1] after presolve, is an empty box: the
        # backends report it as infeasible)
        bad = np.flatnonzero(np.isnan(lb) | np.isnan(ub) | (lb <= ub) & ((lb < 0) | (ub > 1)))
        if bad.size:
            i = int(self.binary[bad[0]])
            raise NotBinaryError(
                f"variable {self.label(i)} is marked binary but has bounds "
                f"[{self.lbx[i]}, {self.ubx[i]}]; a binary needs bounds within [0, 1]. "
                "Declare it with HybridSystem.binary(), or give it bounds [0, 1].")

    def objective(self, x: np.ndarray) -> float:
        """Cost ``0.5 x'Hx + f'x + c`` at ``x``."""
        x = np.asarray(x, float)
        return float(0.5 * x @ self.H @ x + self.f @ x + self.c)

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of bounds, rows and integrality at ``x`` (0 when feasible)."""
        x = np.asarray(x, float)
        ax = self.A @ x
        v = [0.0, *(self.lbx - x), *(x - self.ubx), *(self.lbA - ax), *(ax - self.ubA)]
        xb = x[self.binary]
        v += list(np.minimum(np.abs(xb), np.abs(xb - 1.0)))
        return float(max(v))

    def modes(self, x: np.ndarray) -> np.ndarray:
        """Binary values of ``x`` as an array (stages, binaries per stage), rounded.

        Binaries with no stage (stage -1) are omitted.  Without stage information the
        result is one row holding all binaries.
        """
        xb = np.rint(np.asarray(x, float)[self.binary]).astype(int)
        st = self.binary_stage
        if st.size == 0 or np.all(st < 0):
            return xb.reshape(1, -1)
        keep = st >= 0
        stages = np.unique(st[keep])
        per = [xb[keep][st[keep] == s] for s in stages]
        width = max(p.size for p in per)
        out = np.zeros((stages.size, width), int)
        for i, p in enumerate(per):
            out[i, : p.size] = p
        return out

    def with_bounds(self, lbx: np.ndarray, ubx: np.ndarray) -> MIQP:
        """A copy with other simple bounds (used to fix binaries)."""
        return replace(self, lbx=np.asarray(lbx, float), ubx=np.asarray(ubx, float))
