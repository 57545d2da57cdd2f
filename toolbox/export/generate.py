"""Write the C sources of one MPC step (see :mod:`toolbox.export`)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import templates
from .daqp_source import daqp_source, daqp_version
from .describe import GENERATOR_VERSION, Description, describe
from .errors import ExportError
from .folder import META, replace_daqp, unchanged_files

#: The branch and bounds the exported step can run: ``"hmpc"``, the toolbox's stage-wise
#: tree (``toolbox/backends/csrc/hmpc_tree.c``, the one backend ``cbnb`` runs) over
#: DAQP's QPs; ``"daqp"``, DAQP's own branch and bound.
TREES = ("hmpc", "daqp")
#: The default tree (docs/benchmarks.md, "The tree in the exported C").
DEFAULT_TREE = "hmpc"
#: The toolbox's C sources copied into an export with ``tree="hmpc"``.
TREE_SOURCES = ("hmpc_tree.c", "hmpc_tree.h", "hmpc_presolve.c")


@dataclass(frozen=True)
class Generated:
    """What :func:`generate` did: the folder, its files, the hash, and whether the
    sources were (re)written (False: the folder already held this controller)."""

    out_dir: Path
    name: str
    files: list[str]
    digest: str
    regenerated: bool


def _c_array(ctype: str, name: str, values) -> str:
    vals = np.asarray(values).reshape(-1)
    if vals.size == 0:
        return f"static const {ctype} {name}[1] = {{0}};"
    if ctype == "int":
        body = ", ".join(str(int(v)) for v in vals)
    else:
        body = ", ".join("1e30" if v == np.inf else "-1e30" if v == -np.inf else repr(float(v))
                         for v in vals)
    return f"static const {ctype} {name}[{vals.size}] = {{{body}}};"


def _fill(text: str, values: Mapping[str, object]) -> str:
    for key, val in values.items():
        text = text.replace(f"@{key}@", str(val))
    return text


def _test_vectors(mpc, d: Description, cases) -> str:
    """Test vectors: x0, params (after x0), status, u0, modes, cost of the Python
    controller, one line per case ``(x0, params, previous)``."""
    lines = [str(len(cases))]
    for x0, params, previous in cases:
        pvec = mpc.parameter_vector(x0, params, previous)
        sol = mpc.solve(x0, params, previous=previous)
        if sol.ok:
            w = np.asarray(sol.x, float)
            u, modes, cost, st = mpc.first_input(sol), np.rint(w[d.binary]).astype(int), \
                sol.cost, 0
        else:
            u, modes = np.full(d.u_index.size, np.nan), np.full(d.binary.size, -1)
            cost, st = np.nan, 1 if sol.status.value == "infeasible" else -1
        nums = [*(repr(float(v)) for v in pvec), str(st), *(repr(float(v)) for v in u),
                *(str(int(v)) for v in modes), repr(float(cost))]
        lines.append(" ".join(nums))
    return "\n".join(lines) + "\n"


def default_test_states(mpc, count: int = 20, seed: int = 0) -> np.ndarray:
    """``count`` initial states uniform in the state box (infinite bounds: +-1)."""
    lo = np.where(np.isfinite(mpc.stage.lbx), mpc.stage.lbx, -1.0)
    hi = np.where(np.isfinite(mpc.stage.ubx), mpc.stage.ubx, 1.0)
    return np.random.default_rng(seed).uniform(lo, hi, size=(count, lo.size))


def generate(mpc, out_dir: str | Path, name: str = "hmpc", *,
             daqp_source_path: str | Path | None = None, params: Mapping | None = None,
             test_states: np.ndarray | None = None, test_cases: Sequence | None = None,
             force: bool = False, tree: str = DEFAULT_TREE) -> Generated:
    """Write the C sources, header, Makefile and test vectors of one step of ``mpc``.

    Parameters
    ----------
    mpc : HybridMPC
        The controller (built with ``eliminate=False`` when an applied input is an
        eliminated product factor; the export refuses otherwise).
    out_dir : path
        Target folder (created).
    name : str
        C identifier prefix: ``<name>_step`` in ``<name>.h``.
    daqp_source_path : path, optional
        DAQP's sources (see :func:`toolbox.export.daqp_source.daqp_source`); by default
        the sdist of ``daqp==0.11.*`` cached under ``~/.cache/hmpc``.
    params : mapping, optional
        Parameter values for the test vectors and the nominal point.
    test_states : array (K, nx), optional
        Initial states of the test vectors (default: 20 seeded random states in the box),
        each with ``params`` and no previous step.
    test_cases : sequence of (x0, params, previous), optional
        Test vectors given in full instead (e.g. recorded from a closed loop): the
        arguments of ``mpc.solve(x0, params, previous=previous)``; replaces
        ``test_states``.
    force : bool
        Regenerate even when the folder holds the same controller.
    tree : {"hmpc", "daqp"}
        The branch and bound of the step: ``"hmpc"``, the toolbox's stage-wise tree
        (SOS1 groups per stage, every prune proven; the one backend ``cbnb`` runs) over
        DAQP's QPs, with DAQP's branch and bound answering only when it hands over;
        ``"daqp"``, DAQP's own branch and bound.

    Returns
    -------
    Generated
        ``regenerated`` is False when the hash of the controller (serialised data
        function, layout, options, test inputs) matched the folder's ``meta.json``.
    """
    if not name.isidentifier():
        raise ExportError(f"name must be a C identifier, got {name!r}")
    if tree not in TREES:
        raise ExportError(f"tree must be one of {', '.join(TREES)}, got {tree!r}")
    out = Path(out_dir)
    d = describe(mpc, params)
    cases = _cases(mpc, params, test_states, test_cases)
    digest = d.digest(_digest_extra(mpc, name, params, cases, tree))
    kept = None if force else unchanged_files(out, digest)
    if kept is not None:
        return Generated(out, name, kept, digest, False)
    src = daqp_source(daqp_source_path)
    out.mkdir(parents=True, exist_ok=True)
    files = _write_sources(mpc, d, out, name, src, cases, tree)
    meta = _meta(d, name, digest, problem_hash(mpc), daqp_version(src), files, tree)
    (out / META).write_text(json.dumps(meta, indent=1, default=lambda a: np.asarray(a).tolist()))
    return Generated(out, name, files, digest, True)


def _cases(mpc, params: Mapping | None, test_states: np.ndarray | None,
           test_cases: Sequence | None) -> list:
    """The test vectors' ``(x0, params, previous)``: given in full, or one per initial
    state (default: 20 seeded random states in the box) with ``params``."""
    if test_cases is None:
        states = default_test_states(mpc) if test_states is None else np.atleast_2d(
            np.asarray(test_states, float))
        test_cases = [(x0, params, None) for x0 in states]
    return list(test_cases)


def _digest_extra(mpc, name: str, params: Mapping | None, cases: list, tree: str) -> bytes:
    """What the hash covers beyond the description: the name, the nominal parameters,
    the tree (and its C sources), the test inputs and the templates."""
    extra = json.dumps({"name": name, "params": params or {}, "tree": tree}, sort_keys=True,
                       default=lambda a: np.asarray(a).tolist()).encode()
    for x0, prm, prev in cases:
        extra += mpc.parameter_vector(x0, prm, prev).tobytes()
    if tree == "hmpc":
        extra += b"".join((_csrc() / f).read_bytes() for f in TREE_SOURCES)
    return extra + "".join((templates.HEADER, templates.STEP, templates.CHECK,
                            templates.MAKEFILE)).encode()


def _csrc() -> Path:
    """The folder of the toolbox's own C sources (``toolbox/backends/csrc``)."""
    from ..backends.native import CSRC

    return CSRC


def _write_sources(mpc, d: Description, out: Path, name: str, src: Path,
                   cases: list, tree: str) -> list[str]:
    """DAQP's sources, the tree's (``tree="hmpc"``), the data function, header, step,
    check program, Makefile and test vectors into ``out``; returns the list of files
    (``FILES.txt`` written too)."""
    daqp_files = replace_daqp(out, src)
    tree_files = list(TREE_SOURCES) if tree == "hmpc" else []
    for fname in TREE_SOURCES:
        if fname in tree_files:
            (out / fname).write_bytes((_csrc() / fname).read_bytes())
        elif (out / fname).exists():
            (out / fname).unlink()             # a folder exported before with "hmpc"
    _write_data(d, out, name)
    values = _values(d, name, daqp_version(src), tree)
    (out / f"{name}.h").write_text(_fill(templates.HEADER, values))
    (out / f"{name}.c").write_text(_fill(templates.STEP, values))
    (out / f"{name}_check.c").write_text(_fill(templates.CHECK, values))
    (out / "Makefile").write_text(_fill(templates.MAKEFILE, values))
    (out / "testvectors.txt").write_text(_test_vectors(mpc, d, cases))
    files = [f"{name}.h", f"{name}.c", f"{name}_data.c", f"{name}_data.h",
             f"{name}_check.c", "Makefile", "testvectors.txt", "FILES.txt", META, *tree_files,
             *daqp_files]
    (out / "FILES.txt").write_text("\n".join(files) + "\n")
    return files


def _meta(d: Description, name: str, digest: str, data_hash: str, version: str,
          files: list[str], tree: str) -> dict:
    """``meta.json``: the hashes and the layout the loader needs."""
    return {"hash": digest, "data_hash": data_hash, "name": name,
            "generator": GENERATOR_VERSION, "tree": tree,
            "daqp_version": version, "nx": d.nx, "n_params": d.n_params,
            "nu": int(d.u_index.size), "nb": int(d.binary.size), "n": d.n, "m": d.m,
            "horizon": d.horizon, "modes_per_stage": d.n_modes_per_stage,
            "input_names": d.input_names, "state_names": d.state_names,
            "mode_names": d.mode_names, "layout": d.layout,
            "n_stage_params": d.n_stage_params, "previous_index": d.previous_index,
            "options": d.options, "files": files}


def _write_data(d: Description, out: Path, name: str) -> None:
    """CasADi code generation of the data function as ``<name>_data``."""
    p = ca.SX.sym("p", d.function.numel_in(0))
    fun = ca.Function(f"{name}_data", [p], d.function.call([p]), ["p"],
                      d.function.name_out())
    cg = ca.CodeGenerator(f"{name}_data.c", {"with_header": True})
    cg.add(fun)
    cg.generate(str(out) + "/")


def problem_hash(mpc) -> str:
    """SHA-256 of the controller's parametric MIQP data function (``meta.json``'s
    ``data_hash``: which problem an export belongs to)."""
    return hashlib.sha256(mpc.data.function.serialize().encode()).hexdigest()


def _c_name(text: str) -> str:
    """``text`` with every character that is not valid in a C identifier as ``_``."""
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in text)


def _values(d: Description, name: str, version: str, tree: str) -> dict[str, object]:
    """The template placeholders."""
    consts = "\n".join([
        _c_array("double", "LBW", d.lbw), _c_array("double", "UBW", d.ubw),
        _c_array("int", "BIN", d.binary),
        _c_array("int", "CONT", d.continuous), _c_array("int", "U_IDX", d.u_index),
        _c_array("double", "U_SCALE", d.u_scale),
        _c_array("double", "LBX0", d.lbx0), _c_array("double", "UBX0", d.ubx0),
        _c_array("int", "PAR_START", [row[3] for row in d.layout]),
        _c_array("int", "PAR_SIZE", [row[2] for row in d.layout]),
        _c_array("int", "PREV_IDX", d.previous_index),
        f"#define N_PARDEF {len(d.layout)}"])
    macros = "\n".join(
        f"#define {name.upper()}_PARAM_{_c_name(pname).upper()} {k}  "
        f"/* {pname}: {shape[0]} x {shape[1]} per stage */"
        for k, (pname, shape, _size, _start) in enumerate(d.layout))
    prev = len(d.previous_index)
    is_bin = np.zeros(d.n, dtype=int)
    is_bin[d.binary] = 1
    return {"IS_BIN": ", ".join(map(str, is_bin)), "NAME": name, "NAME_U": name.upper(),
            "GEN": GENERATOR_VERSION, "NX": d.nx,
            "NPARAMS": d.n_params, "NU": d.u_index.size, "NB": d.binary.size,
            "HORIZON": d.horizon, "N": d.n, "M": d.m, "NC": d.continuous.size,
            "BIAS_ZERO": int(d.bias_zero), "CONSTANTS": consts,
            "SZ_W": d.function.sz_w(), "SZ_IW": d.function.sz_iw(),
            "STATES": ", ".join(d.state_names), "INPUTS": ", ".join(d.input_names),
            "NSTAGE": d.n_stage_params, "NPREV": prev, "NBS": d.n_modes_per_stage,
            "DAQP_VERSION": version, "PARAM_MACROS": macros,
            "TREE": int(tree == "hmpc"),
            "TREE_NAME": "the toolbox's stage-wise branch and bound over DAQP's QPs"
            if tree == "hmpc" else "DAQP branch and bound",
            "TREE_OBJ": "hmpc_tree.o hmpc_presolve.o " if tree == "hmpc" else "",
            "STAGE": ", ".join(str(int(v)) for v in d.binary_stage) or "0"}
