"""The human model, the scenario library and format, random motions, and swept volumes."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from robots.errors import ScenarioError
from robots.human import (
    CAPSULE_NAMES,
    Anthropometry,
    HumanModel,
    load_scenario,
    random_scenario,
    scenario_from_dict,
    scenario_names,
)
from robots.human.random_motion import random_scenario_spec
from toolbox.geometry import point_segment_distance

TS, N = 0.05, 5
HORIZON = N * TS  # 0.25 s, the controller's prediction horizon
WORKSPACE = np.array([[0.2, 0.6], [-0.1, 0.4], [0.0, 0.4]])  # YuMi-left work area (m)
LIBRARY = ["paper", "pass_by", "repeated_reach"]


@pytest.fixture(scope="module")
def scenarios():
    out = {name: load_scenario(name) for name in LIBRARY}
    out["random_7"] = random_scenario(7)
    return out


def _fingertips(state) -> np.ndarray:
    """Fingertip points (..., 2, 3): one hand radius beyond the hand axis ends."""
    idx = [CAPSULE_NAMES.index("hand_l"), CAPSULE_NAMES.index("hand_r")]
    p0, p1 = state.P0[..., idx, :], state.P1[..., idx, :]
    d = p1 - p0
    return p1 + state.radii[idx][:, None] * d / np.linalg.norm(d, axis=-1, keepdims=True)


def _in_workspace(points: np.ndarray) -> np.ndarray:
    return np.all((points >= WORKSPACE[:, 0]) & (points <= WORKSPACE[:, 1]), axis=-1)


# ------------------------------------------------------------------------------- the model

def test_anthropometry_of_a_175_m_person():
    body = Anthropometry()
    assert body.stature == pytest.approx(1.75)
    assert body.arm_reach == pytest.approx(0.33 + 0.26 + 0.19)
    model = HumanModel()
    P0, P1, radii = model.capsules(model.rest_pose(1.0, 0.0, np.pi))
    lengths = dict(zip(CAPSULE_NAMES, np.linalg.norm(P1 - P0, axis=-1), strict=True))
    assert lengths["upper_arm_l"] == pytest.approx(0.33)
    assert lengths["forearm_r"] == pytest.approx(0.26)
    assert lengths["hand_l"] + body.hand_radius == pytest.approx(0.19)
    assert lengths["torso"] == pytest.approx(0.52)
    assert radii[CAPSULE_NAMES.index("head")] == pytest.approx(0.12)
    # Feet on the floor: the top of the head is one stature above it.
    head = CAPSULE_NAMES.index("head")
    assert P1[head, 2] + radii[head] == pytest.approx(model.floor_height + 1.75)


def test_capsule_velocities_are_the_derivative_of_the_kinematics():
    model = HumanModel()
    rng = np.random.default_rng(0)
    q, qdot = rng.normal(size=(20, 12)), rng.normal(size=(20, 12))
    V0, V1 = model.capsule_velocities(q, qdot)
    h = 1e-6
    A0, A1, _ = model.capsules(q + h * qdot)
    B0, B1, _ = model.capsules(q - h * qdot)
    np.testing.assert_allclose(V0, (A0 - B0) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(V1, (A1 - B1) / (2 * h), atol=1e-8)


def test_hand_reaches_its_target():
    model = HumanModel()
    body = model.rest_pose(0.92, 0.15, np.pi)
    body[3] = 0.3
    for side, target in (("right", [0.42, 0.25, 0.15]), ("left", [0.40, 0.0, 0.2])):
        q = body.copy()
        sl = slice(8, 12) if side == "right" else slice(4, 8)
        q[sl] = model.arm_angles_for_target(body, side, target)
        P0, P1, radii = model.capsules(q)
        j = CAPSULE_NAMES.index("hand_r" if side == "right" else "hand_l")
        d = (P1[j] - P0[j]) / np.linalg.norm(P1[j] - P0[j])
        np.testing.assert_allclose(P1[j] + radii[j] * d, target, atol=1e-9)


# ---------------------------------------------------------------------------- the library

def test_library_lists_the_shipped_scenarios():
    assert set(LIBRARY) <= set(scenario_names())


def test_state_shapes_and_frame(scenarios):
    sc = scenarios["paper"]
    s = sc.state(3.0)
    assert s.P0.shape == s.P1.shape == s.V0.shape == s.V1.shape == (9, 3)
    assert s.radii.shape == s.v_max.shape == s.a_max.shape == (9,)
    assert s.names == CAPSULE_NAMES
    many = sc.state(np.linspace(0, 1, 4))
    assert many.P0.shape == (4, 9, 3)
    assert sc.floor_height == pytest.approx(-0.9)
    # The person stands on the floor in front of the table, outside the robot's area.
    assert np.all(sc.state(np.arange(0, sc.duration, 0.5)).P0[:, 1, 0] > 0.85)


@pytest.mark.parametrize("name", LIBRARY + ["random_7"])
def test_state_velocities_match_the_motion(scenarios, name):
    sc = scenarios[name]
    t = np.arange(0.0, sc.duration, 0.037)
    h = 1e-5
    s, a, b = sc.state(t), sc.state(t + h), sc.state(t - h)
    np.testing.assert_allclose(s.V0, (a.P0 - b.P0) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(s.V1, (a.P1 - b.P1) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("name", LIBRARY + ["random_7"])
def test_swept_capsules_contain_the_true_motion(scenarios, name):
    """For many t, the true capsules at every time in [t, t + T] (sampled every 5 ms) lie
    inside the swept capsules computed from the state at t alone.

    Capsule (p0, p1, r) lies in capsule (q0, q1, R) if both p0 and p1 are within R - r of the
    segment [q0, q1]: that set is convex, so it holds the whole segment [p0, p1], and adding
    the ball of radius r to both sides gives the inclusion of the capsules.
    """
    sc = scenarios[name]
    starts = np.arange(0.0, sc.duration - HORIZON, 0.05)
    taus = np.linspace(0.0, HORIZON, 51)
    now = sc.state(starts)
    sw = now.swept(HORIZON)
    future = sc.state(starts[:, None] + taus[None, :])  # (nt, ntau, nc, 3)
    slack = (sw.radius - now.radii)[:, None, :]
    q0, q1 = sw.p0[:, None], sw.p1[:, None]
    d0 = point_segment_distance(future.P0, q0, q1)
    d1 = point_segment_distance(future.P1, q0, q1)
    worst = np.max(np.maximum(d0, d1) - slack)
    assert worst <= 1e-9, f"a true capsule leaves its swept volume by {worst:.3g} m"


def test_hands_enter_the_workspace_in_paper_and_repeated_reach(scenarios):
    for name in ("paper", "repeated_reach"):
        sc = scenarios[name]
        t = np.arange(0.0, sc.duration, 0.02)
        inside = _in_workspace(_fingertips(sc.state(t))).any(axis=-1)
        assert inside.mean() > 0.2, name
    t = np.arange(0.0, scenarios["pass_by"].duration, 0.02)
    assert not _in_workspace(_fingertips(scenarios["pass_by"].state(t))).any()


def test_paper_scenario_follows_figs_3_and_4(scenarios):
    """Close to the robot, with a hand in the workspace, over roughly [0, 7] s and
    [12, 20] s (the two halves of this project's pick and place, see the scenario's
    description); well away in between."""
    sc = scenarios["paper"]
    for lo, hi in ((0.0, 7.0), (12.0, 20.0)):
        t = np.arange(lo, hi, 0.02)
        s = sc.state(t)
        near = np.linalg.norm(s.P0[:, 1, :2], axis=-1) < 1.3
        assert near.mean() > 0.9
        assert _in_workspace(_fingertips(s)).any(axis=-1).mean() > 0.3
    far = sc.state(np.arange(8.5, 10.6, 0.1))
    assert np.all(np.linalg.norm(far.P0[:, 1, :2], axis=-1) > 1.6)


# ------------------------------------------------------------------- the format, validated

def _spec(name: str = "paper") -> dict:
    return copy.deepcopy(load_scenario(name).spec)


@pytest.mark.parametrize("edit, match", [
    (lambda s: s.pop("bounds"), r"missing the key\(s\) \['bounds'\]"),
    (lambda s: s.pop("pelvis"), r"missing the key\(s\) \['pelvis'\]"),
    (lambda s: s["pelvis"][2].pop("heading"), r"pelvis\[2\] is missing the key\(s\) \['heading'\]"),
    (lambda s: s.update(walls=[]), r"unknown key\(s\) \['walls'\]"),
    (lambda s: s["pelvis"][3].update(time=1.5), r"pelvis\[3\].time = 1.5 s is not after"),
    (lambda s: s["arms"]["left"][2].update(time=1.0), r"arms.left\[2\].time .* must increase"),
    (lambda s: s["bounds"].update(v_max_body=4.0), r"beyond physical limits"),
    (lambda s: s["bounds"].update(a_max=0.0), r"must be positive"),
    (lambda s: s["bounds"].update(a_max="fast"), r"bounds.a_max must be a finite number"),
    (lambda s: s["pelvis"][1].update(xy=[1.0]), r"pelvis\[1\].xy must be a list of 2"),
    (lambda s: s["pelvis"][5].update(xy=[6.0, 1.5]), r"above the bound .* the controller"),
    (lambda s: s["arms"]["right"][1].update(target=[0.0, 0.2, 0.1]),
     r"arms.right\[1\]: right hand target .* m from the shoulder"),
    (lambda s: s["arms"]["right"][1].update(time=1.6), r"acceleration reaches|speed reaches"),
    (lambda s: s["arms"]["left"][0].update(target=[0.4, 0, 0.2]), r"exactly one of"),
    (lambda s: s["arms"]["left"].__setitem__(1, {"time": 14.0, "joints": [0, 0, 0, 3.0]}),
     r"elbow_flexion = 3.000 rad is outside the human range"),
    (lambda s: s["torso"][1].update(pitch=1.5), r"torso\[1\].pitch = 1.5 rad is outside"),
    (lambda s: s["pelvis"][2].update(xy=[0.6, 0.15]), r"inside the table footprint"),
    (lambda s: s.update(floor_height=-3.0), r"floor_height"),
    (lambda s: s.update(format="v0"), r"format 'v0'"),
    (lambda s: s.update(duration=-1.0), r"duration = -1.0 s must be positive"),
])
def test_invalid_scenarios_are_rejected_with_a_clear_message(edit, match):
    spec = _spec()
    edit(spec)
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(spec)


def test_joint_keyframes_by_name_are_accepted():
    spec = _spec()
    spec["arms"]["left"][1] = {"time": 14.0, "joints": {
        "shoulder_flexion": 0.8, "shoulder_abduction": 0.1, "shoulder_rotation": 0.0,
        "elbow_flexion": 1.2}}
    sc = scenario_from_dict(spec)
    q, _ = sc.pose(14.0)
    np.testing.assert_allclose(q[4:8], [0.8, 0.1, 0.0, 1.2])


def test_load_by_path_and_errors(tmp_path):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(random_scenario(3).spec))
    sc = load_scenario(path)
    assert sc.name == "random_3" and sc.duration == 30.0
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(ScenarioError, match="not valid JSON"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="no scenario named 'nope'"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "missing.json")


def test_robot_base_placement_moves_the_person_into_the_base_frame():
    spec = _spec("repeated_reach")
    moved = copy.deepcopy(spec)
    off = np.array([1.0, -2.0, 0.75])
    for f in moved["pelvis"]:
        f["xy"] = (np.array(f["xy"]) + off[:2]).tolist()
    for frames in moved["arms"].values():
        for f in frames:
            if "target" in f:
                f["target"] = (np.array(f["target"]) + off).tolist()
    moved["robot_base"] = {"xyz": off.tolist(), "yaw": 0.0}
    moved["floor_height"] = spec.get("floor_height", -0.9) + off[2]
    moved["table"] = {"height": off[2], "x": [-0.3 + off[0], 0.7 + off[0]],
                      "y": [-0.7 + off[1], 0.7 + off[1]]}
    a, b = scenario_from_dict(spec).state(3.0), scenario_from_dict(moved).state(3.0)
    np.testing.assert_allclose(b.P1, a.P1, atol=1e-9)
    np.testing.assert_allclose(b.V1, a.V1, atol=1e-9)


# -------------------------------------------------------------------------- random motion

@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_scenarios_respect_the_bounds(seed):
    sc = random_scenario(seed)
    t = np.arange(0.0, sc.duration, 0.002)
    s = sc.state(t)
    speed = np.linalg.norm(np.stack([s.V0, s.V1]), axis=-1)
    assert np.all(speed <= s.v_max + 1e-12)
    acc = np.linalg.norm(np.diff(np.stack([s.V0, s.V1]), axis=1), axis=-1) / 0.002
    assert np.all(acc <= s.a_max + 1e-9)
    assert _in_workspace(_fingertips(s)).any(), "a random operator should reach in"


def test_random_scenarios_are_reproducible_and_fit_tight_bounds():
    assert random_scenario_spec(5) == random_scenario_spec(5)
    assert random_scenario_spec(5) != random_scenario_spec(6)
    tight = {"v_max_body": 1.0, "v_max_arms": 1.2, "a_max": 2.0}
    sc = random_scenario(5, bounds=tight)
    s = sc.state(np.arange(0.0, sc.duration, 0.01))
    assert np.linalg.norm(s.V1, axis=-1).max() <= 1.2


def test_random_reach_targets_are_checked_as_written():
    """Seed 2202 drew a reach target inside the range of motion that its rounding to
    0.1 mm took out of it (shoulder abduction -0.50003 rad): the scenario did not build
    and run 202 of the seed-2000 sweep failed.  Targets are checked as written."""
    from robots.human.random_motion import random_scenario

    sc = random_scenario(2202, duration=12.0)
    assert sc.spec["arms"]["left"], "the reach that failed is in the script"


def test_the_bounds_check_in_windows_gives_the_verdict_of_one_pass():
    """The random generator's check (``first_violation``: 2 s windows, the first that
    shows a violation raises) evaluates every instant of the grid as one call does and
    reaches the same verdict.  Sabotage: skip the last window, and seeds whose script
    breaks its bounds after 28 s pass (seen)."""
    from robots.human.scenario import _CHECK_DT, build_scenario

    verdicts = {False: [], True: []}
    for seed in range(12):
        spec = random_scenario_spec(seed, duration=30.0)
        for windows in (False, True):
            try:
                build_scenario(spec, check_until=30.0, first_violation=windows)
                verdicts[windows].append(None)
            except ScenarioError as err:
                assert "above the bound" in str(err)
                verdicts[windows].append(float(str(err).split("at t = ")[1].split(" s")[0]))
    assert [v is None for v in verdicts[True]] == [v is None for v in verdicts[False]]
    late = [t for t in verdicts[False] if t is not None and t > 28.0]
    assert late and 0 < verdicts[False].count(None) < 12
    for early, full in zip(verdicts[True], verdicts[False], strict=True):
        assert early is None or early <= full + 1e-9      # the first window, not the worst
    # every instant evaluated in a window equals its value in one call
    sc = build_scenario(random_scenario_spec(8, duration=30.0), check_until=30.0)
    t = np.arange(0.0, 30.0 + _CHECK_DT / 2, _CHECK_DT)
    whole = sc.state(t)
    part = sc.state(t[400:800])
    for name in ("P0", "P1", "V0", "V1"):
        np.testing.assert_array_equal(getattr(part, name), getattr(whole, name)[400:800])
