"""toolbox.export.library: CasADi functions as a C library (evaluation functions here;
the QP form is exercised by the manipulator's evasive QP in test_export.py)."""

from __future__ import annotations

import re
import shutil

import casadi as ca
import numpy as np
import pytest

from toolbox import export
from toolbox.export.library import CFunction, generate_library, load_library


def _functions() -> list[CFunction]:
    a, M = ca.SX.sym("a", 3), ca.SX.sym("M", 2, 3)
    mul = ca.Function("demo_mul", [a, M], [ca.mtimes(M, a), ca.sum1(a), M.T],
                      ["a", "M"], ["y", "s", "Mt"])
    x = ca.SX.sym("x", 2)
    clip = ca.Function("demo_clip", [x], [ca.fmin(ca.fmax(x, -1.0), ca.DM([1.0, ca.inf]))],
                       ["x"], ["y"])
    return [CFunction(mul, "M a, sum of a, M'"), CFunction(clip, "x clipped")]


def _cases(count: int = 8) -> dict:
    rng = np.random.default_rng(3)
    mul, clip = [], []
    for _ in range(count):
        a, M, x = rng.normal(size=3), rng.normal(size=(2, 3)), 3 * rng.normal(size=2)
        mul.append(((a, M), (M @ a, a.sum(), M.T)))
        clip.append(((x,), (np.array([np.clip(x[0], -1, 1), max(x[1], -1.0)]),)))
    return {"demo_mul": mul, "demo_clip": clip}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    for tool in ("gcc", "make"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: the export test needs the system C compiler")
    out = tmp_path_factory.mktemp("library") / "demo"
    gen = generate_library(_functions(), out, "demo", test_cases=_cases())
    return out, gen, export.build(out, check=True)


def test_make_check_matches_reference(built):
    _, gen, log = built
    assert gen.regenerated
    assert re.findall(r"matched (\d+) of (\d+): (\w+)", log) == [
        ("8", "8", "demo_mul"), ("8", "8", "demo_clip")], log


def test_loaded_functions_match_numpy(built):
    out, _, _ = built
    lib = load_library(out)
    for (a, M), (y, s, Mt) in _cases(20)["demo_mul"]:
        y_c, s_c, Mt_c = lib.demo_mul(a, M)
        np.testing.assert_allclose(y_c, y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s_c, [s], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(Mt_c, Mt)
    np.testing.assert_array_equal(lib.demo_clip([5.0, 7.0]), [1.0, 7.0])
    with pytest.raises(export.ExportError, match="shape"):
        lib.demo_mul(np.zeros(4), np.zeros((2, 3)))
    with pytest.raises(AttributeError, match="demo_clip"):
        lib.missing  # noqa: B018


def test_wrong_reference_fails_the_check(tmp_path, built):
    cases = _cases(2)
    (a, M), (y, s, Mt) = cases["demo_mul"][1]
    cases["demo_mul"][1] = ((a, M), (y + 1e-6, s, Mt))
    generate_library(_functions(), tmp_path, "demo", test_cases=cases)
    with pytest.raises(export.ExportError, match="demo_mul: vector 1 differs"):
        export.build(tmp_path, check=True)


def test_regeneration_skipped_when_unchanged(built):
    out, gen, _ = built
    stamp = (out / "demo.c").stat().st_mtime_ns
    again = generate_library(_functions(), out, "demo", test_cases=_cases())
    assert not again.regenerated and again.digest == gen.digest
    assert (out / "demo.c").stat().st_mtime_ns == stamp
    changed = generate_library(_functions()[:1], out / "other", "demo",
                               test_cases=_cases())
    assert changed.digest != gen.digest


def test_bad_declarations_name_the_problem(tmp_path):
    x = ca.SX.sym("x", 2)
    bad_name = ca.Function("f", [x], [x], ["in put"], ["y"])
    with pytest.raises(export.ExportError, match="not a C identifier"):
        generate_library([CFunction(bad_name)], tmp_path, "lib")
    qp_x = ca.Function("qp", [x], [ca.SX.eye(2), x, ca.SX(1, 2), x, x],
                       ["x"], ["H", "f", "A", "bu", "bl"])
    with pytest.raises(export.ExportError, match="distinct"):
        generate_library([CFunction(qp_x, qp_outputs=2)], tmp_path, "lib")
    c = ca.SX.sym("c", 2)
    five = ca.vertcat(c, c, 0.0)
    qp_sizes = ca.Function("qp", [c], [ca.SX.eye(2), c, ca.SX(1, 2), five, five],
                           ["c"], ["H", "f", "A", "bu", "bl"])
    with pytest.raises(export.ExportError, match="inconsistent sizes"):
        generate_library([CFunction(qp_sizes, qp_outputs=2)], tmp_path, "lib")
    g = ca.Function("g", [x], [x], ["x"], ["y"])
    with pytest.raises(export.ExportError, match="test case has 2 inputs"):
        generate_library([CFunction(g)], tmp_path, "lib",
                         test_cases={"g": [((np.zeros(2), np.zeros(2)), (np.zeros(2),))]})
