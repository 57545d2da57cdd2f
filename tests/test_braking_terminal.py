"""The braking terminal row of the hybrid MPC (docs/safety.md, "The guarantee inside the
MPC"), the toolbox's terminal auxiliaries it is built on, and the shield telling the
hybrid that its command was replaced.

Sabotages (checked by hand, docs/safety.md): dropping the ``K w`` term or the ``vh tau``
term of the row moves the cut of ``test_the_row_cuts_the_terminal_speed_where_the_stop_
reaches_the_person`` (it fails); dropping both makes the closed-loop test fail; not calling
``command_replaced`` in the shield (or a hybrid that ignores it) fails the memory test.
"""

from __future__ import annotations

import numpy as np
import pytest

from problems.manipulator import ControllerConfig
from problems.manipulator.controllers import HybridController
from problems.manipulator.hybrid_model import manipulator_mpc
from problems.manipulator.safety import PAD_H
from problems.manipulator.shield import lipschitz_radii
from problems.manipulator.study import run
from robots.human import load_scenario
from toolbox.errors import ModelError
from toolbox.hybrid import Cost, HybridSystem
from toolbox.mpc import HybridMPC
from toolbox.solution import Status


def _integrator(terminal_in_stage: bool = False) -> tuple[HybridSystem, Cost]:
    """x+ = x + u, |u| <= 1, one binary; terminal auxiliary w >= |x_N|, w <= 0.5."""
    s = HybridSystem("terminal_aux")
    x = s.state("x", 1, lb=-10, ub=10)
    u = s.input("u", 1, lb=-1, ub=1)
    d = s.binary("d")
    s.set_dynamics(x, x + u)
    w = s.auxiliary("w", 1, lb=0, ub=10, terminal=True)
    s.constraint(w - x, lb=0, terminal=True)
    s.constraint(w + x, lb=0, terminal=True)
    s.constraint(w, ub=0.5, terminal=True)
    if terminal_in_stage:
        s.constraint(u + w, ub=1.0)
    return s, Cost().track(u, 1.0).track(d, 1.0).terminal_track(w, 1e-6)


@pytest.mark.parametrize("backend", ["daqp", "bnb", "enumeration"])
def test_a_terminal_auxiliary_bounds_the_terminal_state(backend):
    # from x0 = 2 in two steps to |x_2| <= 0.5: u = (-0.75, -0.75), cost 1.125 + 1e-6 w^2
    s, cost = _integrator()
    sol = HybridMPC(s, cost, horizon=2, backend=backend).solve([2.0])
    assert sol.status is Status.OPTIMAL
    np.testing.assert_allclose(sol.variables["u"].ravel(), [-0.75, -0.75], atol=1e-7)
    np.testing.assert_allclose(sol.variables["w"].ravel(), [0.5], atol=1e-7)
    assert sol.cost == pytest.approx(1.125 + 1e-6 * 0.25, abs=1e-8)


def test_a_stage_constraint_on_a_terminal_auxiliary_is_refused():
    s, cost = _integrator(terminal_in_stage=True)
    with pytest.raises(ModelError, match="stage constraints may not involve terminal"):
        HybridMPC(s, cost, horizon=2, backend="bnb")


def test_braking_terminal_must_be_true_or_false():
    with pytest.raises(ModelError, match="braking_terminal must be true or false"):
        ControllerConfig(braking_terminal="yes")


# ---------------------------------------------------------------- the row, by hand
V_BAR, A_BRAKE, RHO, V_HUMAN = 3.0, 6.0, 0.5, 2.0     # rad/s, rad/s^2, m, m/s


def _nominal_only(u_nom: float, h: float) -> Status:
    """One joint driven by the nominal acceleration only (the gate closed), from rest
    for N = 5 steps, against one braking row with right-hand side ``h`` (m)."""
    cfg = ControllerConfig(max_pairs=1, braking_terminal=True, gate_corrective=True)
    mpc = manipulator_mpc(np.array([-3.0]), np.array([3.0]), np.array([V_BAR]),
                          np.array([A_BRAKE]), cfg)
    N = cfg.N
    params = {"u_nom": np.full((N, 1), u_nom), "u_dodge": np.full((N, 1), u_nom),
              "q_f": np.array([2.0]), "q_now": np.zeros(1), "E": np.zeros((1, 1)),
              "H": np.array([PAD_H]), "allow": 0.0,
              "K_brake": np.array([[RHO * V_BAR / (2 * A_BRAKE)]]),
              "vh_brake": np.array([V_HUMAN]), "H_brake": np.array([h])}
    return mpc.solve(np.zeros(2), params).status


@pytest.mark.parametrize("u_nom", [6.0, 12.0])
def test_the_row_cuts_the_terminal_speed_where_the_stop_reaches_the_person(u_nom):
    # the nominal ramp reaches qd_N = u_nom * N Ts (1.5 and 3 rad/s).  By hand: braking at
    # 6 rad/s^2 takes qd / 6 s, over which the person comes 2 m/s * qd / 6 closer, and the
    # capsule (lever arm 0.5 m) moves at most 0.5 * qd^2 / 12 <= 0.5 * (3 / 12) qd (exact at
    # the bound 3 rad/s: 0.375 m; 1.375 m in all).  The row admits exactly the clearances
    # h >= (0.5 * 3 / 12 + 2 / 6) * qd_N.
    qd_N = u_nom * 5 * 0.05
    need = (RHO * V_BAR / (2 * A_BRAKE) + V_HUMAN / A_BRAKE) * qd_N
    if u_nom == 12.0:
        assert need == pytest.approx(RHO * qd_N ** 2 / (2 * A_BRAKE) + V_HUMAN * qd_N / A_BRAKE)
        assert need == pytest.approx(1.375)
    assert _nominal_only(u_nom, need * (1 + 1e-3)) is Status.OPTIMAL
    assert _nominal_only(u_nom, need * (1 - 1e-3)) is Status.INFEASIBLE


def test_the_controller_sets_the_row_from_the_shields_lever_arms(yumi):
    # every pair's row: K = rho_c v_bar / (2 a), vh = the part's speed cap, H = stage N's
    cfg = ControllerConfig(braking_terminal=True)
    ctrl = HybridController(yumi, cfg)
    from problems.manipulator.task import task_configurations

    q = task_configurations(yumi)["pick"]
    human = load_scenario("reach_across").state(6.0)
    params, _, rows = ctrl.parameters(q, np.zeros(yumi.n), q, human)
    assert len(rows.pairs) > 0
    rho = lipschitz_radii(yumi)
    for r, (c, j) in enumerate(rows.pairs):
        np.testing.assert_allclose(params["K_brake"][r],
                                   rho[c] * yumi.v_max / (2 * yumi.a_max))
        assert params["vh_brake"][r] == pytest.approx(np.broadcast_to(
            human.v_max, (len(human.radii),))[j])
        assert params["H_brake"][r] == pytest.approx(params["H"][-1][r])
    assert np.all(params["H_brake"][len(rows.pairs):] == PAD_H)


# ---------------------------------------------------------------- closed loop
def test_the_terminal_row_means_fewer_shield_interventions(yumi):
    # repeated_reach's first reach (chosen by measurement, docs/safety.md): the shield
    # refused the hybrid 39 times in 3.5 s with one volume, 13 with the terminal row
    scenario = load_scenario("repeated_reach")
    plain, _ = run(yumi, scenario, "hybrid", ControllerConfig(shield=True), t_max=3.5)
    term, _ = run(yumi, scenario, "hybrid",
                  ControllerConfig(shield=True, braking_terminal=True), t_max=3.5)
    assert plain["contacts_moving"] == term["contacts_moving"] == 0
    assert plain["shield_interventions"] >= 20
    assert term["shield_interventions"] < 0.6 * plain["shield_interventions"]


class _Recording(HybridController):
    """The hybrid, recording the MIQP memory each step starts from."""

    seen: list = []

    def reset(self) -> None:                 # after the run's warm-up step: step 0 next
        super().reset()
        type(self).seen = []

    def command(self, t, q, qd, target, human):
        prev, warm = self.mpc.memory
        type(self).seen.append((prev is None, warm is None))
        return super().command(t, q, qd, target, human)


def test_a_refused_command_is_not_remembered_as_applied(yumi):
    # after a step whose command the shield replaced by braking, the hybrid's MIQP must
    # not start from the refused plan (switching reference, shifted warm start)
    from problems.manipulator.study.sweep import scenario_for_run
    from tests.test_shield_loop import EPISODES, HIT

    scenario = scenario_for_run(EPISODES, HIT)[0]
    metrics, log = run(yumi, scenario, _Recording, ControllerConfig(shield=True), t_max=3.0)
    modes = list(log.mode)
    after_shield = [k + 1 for k, m in enumerate(modes[:-1]) if m == "shield"]
    after_plan = [k + 1 for k, m in enumerate(modes[:-1])
                  if m in ("nominal", "soft", "hard") and log.status[k] == "optimal"]
    assert len(_Recording.seen) == len(modes)
    assert metrics["shield_interventions"] >= 3 and after_plan
    # the check can fail: after an applied plan the memory is there
    assert all(not _Recording.seen[k][0] for k in after_plan)
    assert all(_Recording.seen[k] == (True, True) for k in after_shield)
