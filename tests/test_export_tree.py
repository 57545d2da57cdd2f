"""The exported step's two trees (``toolbox.export.generate(..., tree=)``) against the
Python backends, on the manipulator's MIQPs.

The manipulator's MIQP step (YuMi-left, paper scenario) is exported twice, with the
toolbox's stage-wise tree (``tree="hmpc"``: ``csrc/hmpc_tree.c``, the tree of backend
``cbnb``) and with DAQP's own branch and bound (``tree="daqp"``), compiled with gcc, and
loaded.  On every step of a recorded 12 s closed loop, and on as many MIQPs generated
from them (the recorded parameters at perturbed joint states), each library's verdict
must be that of the Python backends ``cbnb`` and ``daqp`` (infeasible exactly when they
say infeasible), and its optimal cost theirs within 1e-6 (relative).  The Python side
shares no code with the C step but the tree's C source: ``daqp`` is DAQP's Python
package and its branch and bound, with the registry's HiGHS confirmation of
infeasibility.  Skipped, with the reason, without gcc, make or DAQP's sources.
"""

from __future__ import annotations

import numpy as np
import pytest

from toolbox import export
from toolbox.backends import solve

RECORD_S = 12.0
GENERATED = 60
COST_RTOL = 1e-6


def _build_or_skip():
    from tests.test_export import build_tools_or_skip

    return build_tools_or_skip()


@pytest.fixture(scope="module")
def trees():
    """The recording, the Python controller and the two loaded exports, built once and
    cached across sessions (regeneration and make skipped when the hash matches)."""
    import fcntl

    from problems.manipulator.controllers import HybridController
    from problems.manipulator.study.export import record_run
    from robots import load_robot
    from robots.human import load_scenario
    from toolbox.export.daqp_source import cache_dir

    src = _build_or_skip()
    robot = load_robot("yumi_left")
    rec, _ = record_run(robot, load_scenario("paper"), t_max=RECORD_S)
    py = HybridController(robot)
    root = cache_dir() / "tests" / "export-tree-v1"
    root.mkdir(parents=True, exist_ok=True)
    loaded = {}
    with open(root.parent / "export-tree.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for tree in export.TREES:
            out = root / tree
            export.generate(py.mpc, out, "manipulator", daqp_source_path=src,
                            params=rec.step[0][1], test_cases=rec.step, tree=tree)
            export.build(out, check=False)
            loaded[tree] = export.load(out)
    return py, rec, loaded


def _generated(py, rec, count: int, seed: int = 3) -> list:
    """MIQP inputs from the recorded ones: joint positions moved by up to 0.05 rad and
    velocities scaled by 0.5 to 1.5 (clipped into the state box)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(py.mpc.stage.lbx, float), np.asarray(py.mpc.stage.ubx, float)
    picks = rng.choice(len(rec.step), size=count, replace=False)
    cases = []
    for k in picks:
        x0, params, prev = rec.step[k]
        x = np.array(x0, float)
        n = x.size // 2
        x[:n] += rng.uniform(-0.05, 0.05, n)
        x[n:] *= rng.uniform(0.5, 1.5, x.size - n)
        cases.append((np.clip(x, lo, hi), params, prev))
    return cases


def _disagreements(py, ctrl, cases) -> tuple[list, dict]:
    """Where the C library's verdict or cost differs from the Python backends'; and the
    counts of verdicts and of the trees that answered."""
    bad, seen = [], {"optimal": 0, "infeasible": 0, "hmpc": 0, "daqp": 0}
    for k, (x0, params, prev) in enumerate(cases):
        q = py.mpc.miqp(x0, params, prev)
        refs = {name: solve(q, name) for name in ("cbnb", "daqp")}
        pvec = py.mpc.parameter_vector(x0, params, prev)
        _, _, cost = ctrl.raw_step(x0, pvec[len(x0):])
        seen[ctrl.tree_used() or "none"] = seen.get(ctrl.tree_used() or "none", 0) + 1
        seen["optimal" if ctrl.status == 0 else "infeasible"] += ctrl.status in (0, 1)
        for name, ref in refs.items():
            if ref.ok != (ctrl.status == 0) or (not ref.ok and ctrl.status != 1):
                bad.append((k, name, ref.status.value, ctrl.status))
            elif ref.ok and abs(cost - ref.cost) > COST_RTOL * max(1.0, abs(ref.cost)):
                bad.append((k, name, ref.cost, cost))
    return bad, seen


#: (tree, tighten): the toolbox's tree with its tightened relaxation (the root is then
#: usually integral), with bnb's relaxation (about 6 QPs a step: the branching itself is
#: exercised), and DAQP's tree
VARIANTS = [("hmpc", True), ("hmpc", False), ("daqp", None)]


def _check(trees, tree, tighten, cases) -> dict:
    py, _, loaded = trees
    ctrl = loaded[tree]
    assert ctrl.tree == tree
    if tighten is not None:
        ctrl.set_tighten(tighten)
    try:
        bad, seen = _disagreements(py, ctrl, cases)
    finally:
        if tighten is not None:
            ctrl.set_tighten(True)
    assert not bad, bad[:5]
    assert seen[tree] == len(cases), seen       # the tree named is the one that answered
    return seen


@pytest.mark.parametrize("tree, tighten", VARIANTS)
def test_recorded_steps_answer_as_the_python_backends(trees, tree, tighten):
    _, rec, _ = trees
    seen = _check(trees, tree, tighten, rec.step)
    # both verdicts occur on the recorded stretch (the safety rows make some MIQPs
    # infeasible)
    assert seen["optimal"] >= 100 and seen["infeasible"] >= 1, seen


@pytest.mark.parametrize("tree, tighten", VARIANTS)
def test_generated_miqps_answer_as_the_python_backends(trees, tree, tighten):
    py, rec, _ = trees
    seen = _check(trees, tree, tighten, _generated(py, rec, GENERATED))
    assert seen["optimal"] >= GENERATED // 2, seen


def test_tighten_is_refused_for_daqps_tree(trees):
    _, _, loaded = trees
    with pytest.raises(export.ExportError, match="tighten applies to the toolbox's tree"):
        loaded["daqp"].set_tighten(False)


def test_hmpc_tree_solves_fewer_qps_than_daqps(trees):
    """Not a speed claim (no clock): the stage-wise tree with the tightened relaxation
    needs fewer QPs than DAQP's binary tree on the same recorded MIQPs (the node counts
    of docs/benchmarks.md), a structural property of the two searches."""
    py, rec, loaded = trees
    nodes = {}
    for tree, ctrl in loaded.items():
        counts = []
        for x0, params, prev in rec.step:
            pvec = py.mpc.parameter_vector(x0, params, prev)
            ctrl.raw_step(x0, pvec[len(x0):])
            counts.append(ctrl.nodes())
        nodes[tree] = np.asarray(counts)
    assert np.median(nodes["hmpc"]) < np.median(nodes["daqp"]), \
        {t: float(np.median(v)) for t, v in nodes.items()}


def test_unknown_tree_is_refused(tmp_path):
    from problems.bemporad_morari import build as build_problem
    from toolbox.mpc import HybridMPC

    p = build_problem(2)
    mpc = HybridMPC(p.system, p.cost, 2, eliminate=False, backend="daqp")
    with pytest.raises(export.ExportError, match="tree must be one of hmpc, daqp"):
        export.generate(mpc, tmp_path / "x", "x", tree="gurobi")
