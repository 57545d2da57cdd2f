"""Export clearance rows as C: capsules on a kinematic chain against obstacle capsules.

For robot capsules whose axis ends ``P0(q), P1(q)`` (m) are given by a CasADi SX
function of the joint positions ``q``, and ``NH`` obstacle capsules (axis ends and
radius, m), every pair ``p = i NH + j`` (robot capsule i, obstacle j) gets

* the signed distance ``d_p`` (axis distance minus both radii, m), the unit normal
  ``n_p`` from robot to obstacle and the closest-point parameters ``s_p, t_p`` (the
  expressions of :func:`toolbox.geometry.compiled.segment_distance_sx`);
* the position Jacobian of the robot's closest axis point, ``J_p = (1 - s) J0 + s J1``
  (m/rad, ``J0, J1`` the Jacobians of the axis ends), and the row ``n_p' J_p``.

The C function then keeps the ``max_rows`` pairs of smallest distance below ``cutoff``
(ascending; ties by pair index) and writes ``E`` (their rows) and ``H = d - margin``,
padding with zero rows and ``H = pad``.  CasADi generates the kinematics and distances;
the selection is a few lines of C.  See docs/export.md.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..geometry.compiled import segment_distance_sx
from . import clearance_templates as tpl
from .errors import ExportError
from .folder import META, load_built, unchanged_files
from .generate import Generated, _fill


@dataclass(frozen=True)
class ClearanceSpec:
    """What the clearance rows are computed from.

    Attributes
    ----------
    capsule_ends : casadi.Function
        SX function ``q (n) -> (P0 (3, nc), P1 (3, nc))``, capsule axis ends, m.
    radii : numpy.ndarray
        Robot capsule radii (nc,), m.
    n_obstacles : int
        Number of obstacle capsules NH (fixed; place unused ones far away).
    max_rows : int
        Rows of E and H.
    cutoff : float
        Pairs at this distance or more get no row, m.
    margin : float
        ``H = d - margin``, m.
    pad : float
        ``H`` of the padding rows (E rows zero).
    """

    capsule_ends: ca.Function
    radii: np.ndarray
    n_obstacles: int
    max_rows: int
    cutoff: float
    margin: float
    pad: float

    @property
    def n(self) -> int:
        """Joints (entries of q)."""
        return int(self.capsule_ends.numel_in(0))

    @property
    def n_capsules(self) -> int:
        """Robot capsules nc."""
        return int(np.asarray(self.radii).size)


def clearance_function(spec: ClearanceSpec, name: str = "clearance") -> ca.Function:
    """``(q, O (7, NH)) -> (D, NRM (3, P), S, T, ROW (P, n), JP (3P, n))`` over all pairs.

    ``O``'s columns are obstacle capsules ``(p0, p1, radius)``; pair ``p = i NH + j``.
    """
    n, nc, nh = spec.n, spec.n_capsules, int(spec.n_obstacles)
    if nc < 1 or nh < 1:
        raise ExportError("clearance rows need at least one robot and one obstacle capsule")
    if spec.capsule_ends.n_out() != 2 or spec.capsule_ends.size_out(0) != (3, nc):
        raise ExportError(f"capsule_ends must map q to (P0, P1), each (3, {nc}); got "
                          f"{spec.capsule_ends}")
    q = ca.SX.sym("q", n)
    O = ca.SX.sym("O", 7, nh)
    P0, P1 = spec.capsule_ends(q)
    J0 = ca.jacobian(ca.vec(P0), q)
    J1 = ca.jacobian(ca.vec(P1), q)
    radii = np.asarray(spec.radii, float).reshape(-1)
    D, NRM, S, T, ROW, JP = [], [], [], [], [], []
    for i in range(nc):
        a0, a1 = P0[:, i], P1[:, i]
        Ja, Jb = J0[3 * i:3 * i + 3, :], J1[3 * i:3 * i + 3, :]
        for j in range(nh):
            b0, b1, rb = O[0:3, j], O[3:6, j], O[6, j]
            dist, s, t, nrm = segment_distance_sx(a0, a1, b0, b1)
            Jp = (1.0 - s) * Ja + s * Jb
            D.append(dist - radii[i] - rb)
            NRM.append(nrm)
            S.append(s)
            T.append(t)
            ROW.append(ca.mtimes(nrm.T, Jp))
            JP.append(Jp)
    outs = [ca.vertcat(*D), ca.horzcat(*NRM), ca.vertcat(*S), ca.vertcat(*T),
            ca.vertcat(*ROW), ca.vertcat(*JP)]
    return ca.Function(name, [q, O], [ca.densify(o) for o in outs], ["q", "O"],
                       ["D", "NRM", "S", "T", "ROW", "JP"])


def obstacle_array(S0, S1, SR) -> np.ndarray:
    """Obstacle capsules as the C layout ``[NH][7]`` = (p0, p1, radius), m."""
    S0, S1 = np.atleast_2d(np.asarray(S0, float)), np.atleast_2d(np.asarray(S1, float))
    SR = np.asarray(SR, float).reshape(-1)
    return np.column_stack([S0, S1, SR])


def _digest(spec: ClearanceSpec, name: str, vectors: str) -> str:
    h = hashlib.sha256()
    h.update(spec.capsule_ends.serialize().encode())
    h.update(np.asarray(spec.radii, float).tobytes())
    h.update(json.dumps([name, spec.n_obstacles, spec.max_rows, spec.cutoff, spec.margin,
                         spec.pad]).encode())
    h.update((tpl.HEADER + tpl.ROWS + tpl.CHECK + tpl.MAKEFILE).encode())
    h.update(vectors.encode())
    return h.hexdigest()


def _vectors(spec: ClearanceSpec, cases, reference) -> str:
    """Test vectors: q, obstacles, then the reference's E (column-major), H, pairs."""
    lines = [str(len(cases))]
    for q, S0, S1, SR in cases:
        E, H, pairs = reference(q, S0, S1, SR)
        E = np.asarray(E, float).reshape(spec.max_rows, spec.n)
        pairs = np.asarray(pairs, int).reshape(-1, 2)
        idx = np.full(spec.max_rows, -1)
        idx[:len(pairs)] = pairs[:, 0] * spec.n_obstacles + pairs[:, 1]
        nums = [*map(repr, map(float, np.asarray(q, float))),
                *map(repr, map(float, obstacle_array(S0, S1, SR).reshape(-1))),
                *map(repr, map(float, E.reshape(-1, order="F"))),
                *map(repr, map(float, np.asarray(H, float))), str(len(pairs)),
                *map(str, idx)]
        lines.append(" ".join(nums))
    return "\n".join(lines) + "\n"


def generate_clearance(spec: ClearanceSpec, out_dir: str | Path, name: str, *,
                       test_cases: Sequence = (),
                       reference: Callable | None = None,
                       force: bool = False) -> Generated:
    """Write the C sources, header, Makefile and test vectors of the clearance rows.

    Parameters
    ----------
    spec : ClearanceSpec
    out_dir : path
    name : str
        C name: the function ``<name>`` (and ``<name>_pair_data``) in ``<name>.h``.
    test_cases : sequence of (q, S0 (NH, 3), S1 (NH, 3), SR (NH,))
        Inputs of the test vectors (rad, m).
    reference : callable ``(q, S0, S1, SR) -> (E (max_rows, n), H, pairs (k, 2))``
        The Python rows the C ones must equal (``make check``: 1e-9).
    force : bool
        Regenerate even when ``meta.json`` holds the same hash.
    """
    if not name.isidentifier():
        raise ExportError(f"name must be a C identifier, got {name!r}")
    if test_cases and reference is None:
        raise ExportError("test_cases need a reference function to compute the expected "
                          "rows")
    out = Path(out_dir)
    vectors = _vectors(spec, list(test_cases), reference) if test_cases else "0\n"
    digest = _digest(spec, name, vectors)
    meta_path = out / META
    files = [f"{name}.h", f"{name}.c", f"{name}_kin.c", f"{name}_kin.h", f"{name}_check.c",
             "Makefile", "testvectors.txt", META]
    if not force and unchanged_files(out, digest, files) is not None:
        return Generated(out, name, files, digest, False)
    out.mkdir(parents=True, exist_ok=True)
    fun = clearance_function(spec, f"{name}_kin")
    cg = ca.CodeGenerator(f"{name}_kin.c", {"with_header": True})
    cg.add(fun)
    cg.generate(str(out) + "/")
    nc, nh = spec.n_capsules, int(spec.n_obstacles)
    values = {"NAME": name, "NAME_U": name.upper(), "NQ": spec.n, "NC": nc, "NH": nh,
              "NP": nc * nh, "MAXR": spec.max_rows, "CUTOFF": repr(float(spec.cutoff)),
              "MARGIN": repr(float(spec.margin)), "PAD": repr(float(spec.pad)),
              "SZ_W": fun.sz_w(), "SZ_IW": fun.sz_iw()}
    (out / f"{name}.h").write_text(_fill(tpl.HEADER, values))
    (out / f"{name}.c").write_text(_fill(tpl.ROWS, values))
    (out / f"{name}_check.c").write_text(_fill(tpl.CHECK, values))
    (out / "Makefile").write_text(_fill(tpl.MAKEFILE, values))
    (out / "testvectors.txt").write_text(vectors)
    meta = {"hash": digest, "name": name, "kind": "clearance_rows", "nq": spec.n,
            "n_capsules": nc, "n_obstacles": nh, "max_rows": spec.max_rows,
            "cutoff": spec.cutoff, "margin": spec.margin, "pad": spec.pad, "files": files}
    meta_path.write_text(json.dumps(meta, indent=1))
    return Generated(out, name, files, digest, True)


_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)


class ClearanceRowsLibrary:
    """The built clearance rows (``lib<name>.so``) called from Python.

    ``rows(q, S0, S1, SR)`` returns ``(E (max_rows, n), H (max_rows,), pairs (k, 2))``;
    ``pair_data()`` the all-pairs results of the last call.  Not thread-safe.
    """

    def __init__(self, out_dir: str | Path) -> None:
        out = Path(out_dir)
        meta, self._lib = load_built(out, "generate_clearance")
        self.meta = meta
        self._rows = getattr(self._lib, meta["name"])
        self._rows.argtypes = [_D, _D, _D, _D, _I]
        self._rows.restype = ctypes.c_int
        self._pairs = getattr(self._lib, f"{meta['name']}_pair_data")
        self._pairs.argtypes = [_D, _D, _D, _D, _D]
        self.n, self.nc = meta["nq"], meta["n_capsules"]
        self.nh, self.max_rows = meta["n_obstacles"], meta["max_rows"]
        P = self.nc * self.nh
        self._q = np.zeros(self.n)
        self._obst = np.zeros(7 * self.nh)
        self._E = np.zeros(self.max_rows * self.n)
        self._H = np.zeros(self.max_rows)
        self._idx = np.zeros(self.max_rows, dtype=np.intc)
        self._d, self._nrm = np.zeros(P), np.zeros(3 * P)
        self._s, self._t, self._jp = np.zeros(P), np.zeros(P), np.zeros(3 * P * self.n)

    def rows(self, q, S0, S1, SR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """E (max_rows, n), H (max_rows,), pairs (k, 2) (robot capsule, obstacle)."""
        self._q[:] = np.asarray(q, float).reshape(-1)
        obst = obstacle_array(S0, S1, SR)
        if obst.shape != (self.nh, 7):
            raise ExportError(f"the exported rows take {self.nh} obstacle capsules, got "
                              f"{obst.shape[0]}")
        self._obst[:] = obst.reshape(-1)
        k = self._rows(self._q.ctypes.data_as(_D), self._obst.ctypes.data_as(_D),
                       self._E.ctypes.data_as(_D), self._H.ctypes.data_as(_D),
                       self._idx.ctypes.data_as(_I))
        idx = self._idx[:k]
        pairs = np.column_stack([idx // self.nh, idx % self.nh]).astype(int)
        E = self._E.reshape(self.n, self.max_rows).T.copy()
        return E, self._H.copy(), pairs

    def pair_data(self) -> dict[str, np.ndarray]:
        """All pairs of the last call: distance (nc, nh), normal (nc, nh, 3), s, t
        (nc, nh), jacobian (nc, nh, 3, n)."""
        self._pairs(self._d.ctypes.data_as(_D), self._nrm.ctypes.data_as(_D),
                    self._s.ctypes.data_as(_D), self._t.ctypes.data_as(_D),
                    self._jp.ctypes.data_as(_D))
        shape = (self.nc, self.nh)
        return {"distance": self._d.reshape(shape).copy(),
                "normal": self._nrm.reshape(*shape, 3).copy(),
                "s": self._s.reshape(shape).copy(), "t": self._t.reshape(shape).copy(),
                "jacobian": self._jp.reshape(*shape, 3, self.n).copy()}


def load_clearance(out_dir: str | Path) -> ClearanceRowsLibrary:
    """The built clearance rows in ``out_dir``."""
    return ClearanceRowsLibrary(out_dir)
