"""The exported C step (toolbox.export) against the Python controller (daqp backend).

Bemporad-Morari, N = 5: 200 initial states through ``make check`` (C) and through the
loaded shared library, a 20-step closed loop, and the skipped regeneration.  Skipped,
with the reason, when gcc/make or DAQP's source distribution cannot be had.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from problems.bemporad_morari import build as build_problem
from problems.bemporad_morari import rotation
from toolbox import export
from toolbox.mpc import HybridMPC

N = 5
STATES = 200


def _mpc() -> HybridMPC:
    p = build_problem(N)
    return HybridMPC(p.system, p.cost, N, eliminate=False, backend="daqp")


def _states() -> np.ndarray:
    return np.random.default_rng(7).uniform(-10.0, 10.0, size=(STATES, 2))


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """Generate and build once per session: (mpc, folder, make output)."""
    for tool in ("gcc", "make"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: the export test needs the system C compiler")
    try:
        src = export.daqp_source()
    except export.ExportError as err:
        pytest.skip(f"DAQP source distribution unavailable: {err}")
    mpc = _mpc()
    out = tmp_path_factory.mktemp("export") / "bm"
    gen = export.generate(mpc, out, "bm", daqp_source_path=src, test_states=_states())
    assert gen.regenerated
    log = export.build(out, check=True)
    return mpc, out, log


def _same(u, modes, cost, u_ref, modes_ref, cost_ref) -> bool:
    if np.all(np.abs(u - u_ref) <= 1e-8) and np.array_equal(modes, modes_ref):
        return True
    return abs(cost - cost_ref) <= 1e-6 * max(1.0, abs(cost_ref))


def test_make_check_matches_python(exported):
    _, _, log = exported
    found = re.search(r"matched (\d+) of (\d+)", log)
    assert found, log
    assert found.group(1) == found.group(2) == str(STATES), log


def test_known_optimum(exported):
    _, out, _ = exported
    ctrl = export.load(out)
    u, modes, cost = ctrl.step([1.0, 0.0])
    assert ctrl.status == 0
    assert cost == pytest.approx(1.50477305, abs=1e-8)
    assert modes.shape == (N, 2)


def test_loaded_library_matches_python(exported):
    mpc, out, _ = exported
    ctrl = export.load(out)
    mismatches = []
    for k, x0 in enumerate(_states()):
        sol = mpc.solve(x0)
        ctrl.reset()
        u, modes, cost = ctrl.step(x0)
        if not sol.ok:
            if ctrl.status == 0:
                mismatches.append((k, "python found no solution"))
            continue
        if ctrl.status != 0:
            mismatches.append((k, f"C status {ctrl.status}"))
            continue
        if not _same(u, modes, cost, mpc.first_input(sol), np.asarray(sol.modes), sol.cost):
            mismatches.append((k, u, mpc.first_input(sol), cost, sol.cost))
    assert not mismatches, mismatches[:5]


def _plant(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    A = rotation(np.pi / 3) if x[0] >= 0 else rotation(-np.pi / 3)
    return A @ x + np.array([0.0, 1.0]) * u[0]


def test_closed_loop_equals_python(exported):
    _, out, _ = exported
    mpc = _mpc()
    ctrl = export.load(out)
    x_py = x_c = np.array([-8.0, -2.0])   # stays out of the gap -1e-6 < x1 < 0
    for _ in range(20):
        u_py, sol = mpc.step(x_py)
        u_c, modes, cost = ctrl.step(x_c)
        assert ctrl.status == 0 and sol.ok
        assert np.allclose(u_c, u_py, atol=1e-8, rtol=0)
        # near the origin a late stage's region can be a tie (equal costs)
        assert np.array_equal(modes, np.asarray(sol.modes)) or \
            abs(cost - sol.cost) <= 1e-6 * max(1.0, abs(sol.cost))
        assert cost == pytest.approx(sol.cost, rel=1e-6, abs=1e-9)
        x_py, x_c = _plant(x_py, u_py), _plant(x_c, u_c)
    assert np.allclose(x_c, x_py, atol=1e-8, rtol=0)


def test_regeneration_skipped_when_unchanged(exported):
    _, out, _ = exported
    stamp = (out / "bm.c").stat().st_mtime_ns
    again = export.generate(_mpc(), out, "bm", test_states=_states())
    assert not again.regenerated
    assert (out / "bm.c").stat().st_mtime_ns == stamp
    listed = (out / "FILES.txt").read_text().split()
    assert "bm.h" in listed and all((out / f).is_file() for f in listed)


def test_applied_input_is_the_first_stage_decision():
    from toolbox.export.describe import _applied_input_index

    mpc = _mpc()
    idx, scale = _applied_input_index(mpc)
    assert idx.tolist() == [0] and scale.tolist() == [1.0]


def test_missing_compiler_names_the_fix(tmp_path, monkeypatch):
    (tmp_path / "Makefile").write_text("all:\n")
    monkeypatch.setattr(shutil, "which", lambda tool: None)
    with pytest.raises(export.ExportError, match="install"):
        export.build(tmp_path)


def test_bad_daqp_source_path(tmp_path):
    with pytest.raises(export.ExportError, match="no DAQP C sources"):
        export.daqp_source(tmp_path)


def test_cli_export_writes_sources(exported, tmp_path, capsys):
    from toolbox.cli import main

    out = tmp_path / "cli"
    assert main(["export", "bemporad_morari", "--horizon", "3", "--out", str(out),
                 "--no-build"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert (out / "bemporad_morari.h").is_file() and (out / "Makefile").is_file()


def test_changed_controller_regenerates(exported, tmp_path):
    p = build_problem(3)
    mpc = HybridMPC(p.system, p.cost, 3, eliminate=False)
    states = np.array([[1.0, 0.0], [2.0, -1.0]])
    first = export.generate(mpc, tmp_path, "bm3", test_states=states)
    same = export.generate(mpc, tmp_path, "bm3", test_states=states)
    other = HybridMPC(p.system, p.cost, 4, eliminate=False)
    changed = export.generate(other, tmp_path, "bm3", test_states=states)
    assert first.regenerated and not same.regenerated and changed.regenerated
    assert first.digest == same.digest != changed.digest
