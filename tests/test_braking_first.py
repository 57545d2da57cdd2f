"""The first-step braking row of the hybrid MPC (docs/safety.md, "The first-step braking
row"): the state the first command leads to must be able to brake to rest clear of the
person's occupancy, the shield's own condition to first order.

Sabotages: dropping the ``G qd_next`` term or the ``vh tau`` term of the row, or the
straddling joints' share of ``vh``, moves the cut of
``test_the_row_admits_exactly_the_clearance_the_stop_needs`` (it fails; two of them are
applied below, the rest were checked by hand, docs/safety.md); a chord through the wrong
points fails the chord test; the evasive step restored after an infeasible recovery
(instead of braking) fails the closed-loop test (by hand).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from problems.manipulator import ControllerConfig
from problems.manipulator.controllers import HybridController
from problems.manipulator.hybrid_model import manipulator_mpc
from problems.manipulator.safety import PAD_H, SafetyRows, braking_first_rows, square_chord
from problems.manipulator.shield import lipschitz_radii
from problems.manipulator.study import run
from robots.human import load_scenario
from toolbox.errors import ModelError
from toolbox.solution import Status

TS, A_BRAKE, RHO, V_HUMAN, V_BAR = 0.05, 6.0, 0.5, 2.0, 3.0   # s, rad/s^2, m, m/s, rad/s


def test_the_chord_of_the_square_bounds_it_over_the_interval_and_nowhere_tighter():
    rng = np.random.default_rng(7)
    lo = rng.uniform(-3, 3, 200)
    hi = lo + rng.uniform(0, 1, 200)
    alpha, beta = square_chord(lo, hi)
    for t in np.linspace(0, 1, 11):
        x = lo + t * (hi - lo)
        assert np.all(x ** 2 <= alpha * x + beta + 1e-12)
    np.testing.assert_allclose(alpha * lo + beta, lo ** 2, atol=1e-12)
    np.testing.assert_allclose(alpha * hi + beta, hi ** 2, atol=1e-12)
    a, b = square_chord(np.array([1.2]), np.array([1.2]))      # a point: the tangent
    assert a[0] == pytest.approx(2.4) and b[0] == pytest.approx(-1.44)


def test_braking_first_must_be_true_or_false():
    with pytest.raises(ModelError, match="braking_first must be true or false"):
        ControllerConfig(braking_first="yes")


def _nominal_only(qd0: float, u_nom: float, h: float) -> Status:
    """One joint at speed ``qd0`` driven by the nominal acceleration only (the gate
    closed), N = 5, against one first-step braking row (a pair with E = 0 and clearance
    ``h``, m) built by ``braking_first_rows`` for first-step speeds ``qd0 -+ Ts a``."""
    cfg = ControllerConfig(max_pairs=1, braking_first=True, gate_corrective=True)
    mpc = manipulator_mpc(np.array([-3.0]), np.array([3.0]), np.array([V_BAR]),
                          np.array([A_BRAKE]), cfg)
    N = cfg.N
    pair = SafetyRows(np.zeros((1, 1)), np.array([h]), np.array([[0, 0]]), None, None)
    brk = braking_first_rows(pair, np.array([[RHO]]), np.array([qd0 - TS * A_BRAKE]),
                             np.array([qd0 + TS * A_BRAKE]), np.array([A_BRAKE]),
                             np.array([V_HUMAN]), N)
    params = {"u_nom": np.full((N, 1), u_nom), "u_dodge": np.full((N, 1), u_nom),
              "q_f": np.array([2.0]), "q_now": np.zeros(1), "E": np.zeros((1, 1)),
              "H": np.array([PAD_H]), "allow": 0.0, **brk.parameters()}
    return mpc.solve(np.array([0.0, qd0]), params).status


@pytest.mark.parametrize("qd0, u_nom", [(1.0, 4.0), (-1.0, -4.0), (0.1, 2.0), (0.0, 0.0)])
def test_the_row_admits_exactly_the_clearance_the_stop_needs(qd0, u_nom):
    # qd_1 = qd0 + Ts u_nom.  By hand: braking at 6 rad/s^2 takes |qd_1| / 6 s, over which
    # the person comes 2 m/s * |qd_1| / 6 closer, and the capsule (lever arm 0.5 m) moves
    # at most 0.5 * qd_1^2 / 12, bounded linearly over the speeds the first step can reach
    # (|u| <= 6: qd0 -+ 0.3): on the chord of qd^2 when they lie on one side of zero, by
    # max|qd| * |qd_1| / 12 when they straddle it (0.1 rad/s; at rest it needs nothing)
    lo, hi = qd0 - TS * A_BRAKE, qd0 + TS * A_BRAKE
    qd1 = qd0 + TS * u_nom
    if lo < 0 < hi:
        path = max(-lo, hi) * abs(qd1) / (2 * A_BRAKE)
    else:
        path = ((lo + hi) * qd1 - lo * hi) / (2 * A_BRAKE)
    assert path >= qd1 ** 2 / (2 * A_BRAKE)
    need = RHO * path + V_HUMAN * abs(qd1) / A_BRAKE
    if qd0 == 0.0:
        assert need == 0.0
        assert _nominal_only(qd0, u_nom, 0.0) is Status.OPTIMAL
        assert _nominal_only(qd0, u_nom, -1e-3) is Status.INFEASIBLE
        return
    assert _nominal_only(qd0, u_nom, need * (1 + 1e-3)) is Status.OPTIMAL
    assert _nominal_only(qd0, u_nom, need * (1 - 1e-3)) is Status.INFEASIBLE


def test_only_the_first_stage_carries_the_row():
    # the same joint keeps accelerating after stage 0: rows of the later stages are empty
    # (on = 0, E = G = 0, vh = 0, H padded), so a clearance that only the first speed
    # fits is enough, though qd at stage 5 is 3 x larger
    qd0, u_nom = 1.0, 4.0
    lo, hi = qd0 - TS * A_BRAKE, qd0 + TS * A_BRAKE
    qd1 = qd0 + TS * u_nom
    need = RHO * ((lo + hi) * qd1 - lo * hi) / (2 * A_BRAKE) + V_HUMAN * qd1 / A_BRAKE
    assert _nominal_only(qd0, u_nom, need * (1 + 1e-3)) is Status.OPTIMAL


def test_the_controller_sets_the_row_from_the_shields_lever_arms(yumi):
    # every pair's row at stage 0, against the occupancy one interval ahead: E and the
    # pairs of those rows, G = rho_c alpha / (2 a) (0 for joints whose speeds straddle
    # zero), vh = the part's speed cap (+ rho_c m / 2 for those), H = H_1 - rho_c beta /
    # (2 a), over the speeds any mode of the first step reaches; nothing after stage 0
    from problems.manipulator.controllers import swept_volumes
    from problems.manipulator.safety import robot_geometry, safety_rows
    from problems.manipulator.task import task_configurations

    cfg = ControllerConfig(braking_first=True)
    ctrl = HybridController(yumi, cfg)
    q = task_configurations(yumi)["pick"]
    qd = np.array([-1.0, -0.5, -0.1, 0.0, 0.1, 0.5, 1.0])[: yumi.n]
    human = load_scenario("reach_across").state(6.0)
    params, _, _ = ctrl.parameters(q, qd, q, human)
    ahead, _ = swept_volumes(human, cfg.Ts, allow_shift=False)
    rows = safety_rows(robot_geometry(yumi, q), ahead.p0, ahead.p1, ahead.radius, cfg)
    k = len(rows.pairs)
    assert k > 0
    rho, a = lipschitz_radii(yumi), yumi.a_max
    u0 = np.vstack([params["u_nom"][0], params["u_dodge"][0]])
    lo = np.clip(qd + TS * np.minimum(u0.min(0), -ctrl.a_lim), -ctrl.v_lim, ctrl.v_lim)
    hi = np.clip(qd + TS * np.maximum(u0.max(0), ctrl.a_lim), -ctrl.v_lim, ctrl.v_lim)
    cross = (lo < 0) & (hi > 0)
    assert cross.any() and not cross.all()
    G, H1 = params["G_brake1"], params["H_brake1"]
    np.testing.assert_allclose(params["E_brake1"][0], rows.E)
    v_cap = np.broadcast_to(human.v_max, (len(human.radii),))
    for r, (c, j) in enumerate(rows.pairs):
        lever = rho[c] / (2 * a)
        np.testing.assert_allclose(G[0, r], np.where(cross, 0.0, lever * (lo + hi)))
        assert params["vh_brake1"][0, r] == pytest.approx(
            v_cap[j] + 0.5 * rho[c] @ np.where(cross, np.maximum(-lo, hi), 0.0))
        assert H1[0, r] == pytest.approx(rows.H[r] + lever @ np.where(cross, 0.0, lo * hi))
    np.testing.assert_array_equal(params["on_brake1"][:, 0], [1.0] + [0.0] * (cfg.N - 1))
    assert np.all(G[1:] == 0) and np.all(params["vh_brake1"][1:] == 0)
    assert np.all(params["E_brake1"][1:] == 0)
    assert np.all(H1[1:] == PAD_H) and np.all(H1[0, k:] == PAD_H)


def test_the_first_step_row_leaves_the_shield_little_to_refuse():
    # the paper scenario on UR5, its first 12 s (the first approach), behind the shield:
    # without the row the shield refuses the hybrid's recovery and evasive commands (they
    # know no braking condition); with it the hybrid keeps its first step brakeable or
    # brakes by itself.  Both stay clear while moving (the shield's claim).
    from robots import load_robot

    ur5 = load_robot("ur5")
    scenario = load_scenario("paper")
    plain, _ = run(ur5, scenario, "hybrid", ControllerConfig(shield=True), t_max=12.0)
    first, log = run(ur5, scenario, "hybrid",
                     ControllerConfig(shield=True, braking_first=True), t_max=12.0)
    assert plain["contacts_moving"] == first["contacts_moving"] == 0
    assert plain["shield_interventions"] >= 30
    assert first["shield_interventions"] <= 0.1 * plain["shield_interventions"]
    # and the arm still works: most steps follow a plan of the MIQP
    planned = sum(m in ("nominal", "soft", "hard") for m in log.mode)
    assert planned >= 0.6 * len(log.mode)


# ---------------------------------------------------------------- tests of the tests
def _zero_G(b):
    return dataclasses.replace(b, G=np.zeros_like(b.G))


def _bare_vh(b):
    """vh without the straddling joints' share: the part's speed alone."""
    return dataclasses.replace(b, vh=np.where(b.vh > 0, V_HUMAN, 0.0))


@pytest.mark.parametrize("broken, case", [(_zero_G, (1.0, 4.0)), (_bare_vh, (0.1, 2.0)),
                                          (_zero_G, (-1.0, -4.0))])
def test_the_known_answer_catches_a_broken_row(broken, case, monkeypatch):
    real = braking_first_rows
    monkeypatch.setitem(globals(), "braking_first_rows",
                        lambda *a, **k: broken(real(*a, **k)))
    with pytest.raises(AssertionError):
        test_the_row_admits_exactly_the_clearance_the_stop_needs(*case)
