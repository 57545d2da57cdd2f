"""robots: the YuMi-left description, the loader and its errors, the fitted capsules."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots import LinkCapsule, available_robots, fit_capsule, load_robot
from robots.capsule_fit import collision_balls
from robots.errors import RobotModelError
from robots.loader import _REGISTRY

from .small_robot import small_urdf

YUMI_JOINTS = ("joint_1_l", "joint_2_l", "joint_7_l", "joint_3_l",
               "joint_4_l", "joint_5_l", "joint_6_l")
# Joint origins at q = 0 in the body frame, m (shared/notes/yumi-left-arm.md).
YUMI_FK_TABLE = {
    "link_1_l": (0.0536, 0.0725, 0.4149), "link_2_l": (0.1178, 0.1252, 0.4781),
    "link_3_l": (0.2756, 0.1658, 0.5431), "link_4_l": (0.3636, 0.1669, 0.5574),
    "link_5_l": (0.4906, 0.0792, 0.4874), "link_6_l": (0.5260, 0.0080, 0.4204),
    "link_7_l": (0.5646, -0.0006, 0.4174), "gripper_l_base": (0.5686, -0.0050, 0.4136),
}
YUMI_LINK_LENGTHS = (0.1044, 0.1754, 0.0892, 0.1695, 0.1040, 0.0396)


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ("yumi_left", "panda", "ur5")}


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip((p - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - a - t * ab)


def _random_q(robot, rng):
    return rng.uniform(np.maximum(robot.q_lower, -np.pi), np.minimum(robot.q_upper, np.pi))


# --------------------------------------------------------------------------- YuMi-left


def test_yumi_forward_kinematics_at_zero_reproduces_the_table(robots):
    robot = robots["yumi_left"]
    q0 = np.zeros(robot.n)
    for link, expected in YUMI_FK_TABLE.items():
        got = robot.frame_placement(q0, link).translation
        np.testing.assert_allclose(got, expected, atol=1e-4, err_msg=link)
    origins = [robot.frame_placement(q0, f"link_{i}_l").translation for i in range(1, 8)]
    lengths = np.linalg.norm(np.diff(origins, axis=0), axis=1)
    np.testing.assert_allclose(lengths, YUMI_LINK_LENGTHS, atol=1e-4)


def test_yumi_joint_order_axes_and_limits():
    robot = load_robot("yumi_left", YUMI_JOINTS)
    model = robot.model
    assert [model.names[j] for j in range(1, model.njoints)] == list(YUMI_JOINTS)
    assert all(model.joints[j].shortname() == "JointModelRZ" for j in range(1, model.njoints))
    np.testing.assert_allclose(robot.q_upper, [2.94088, 0.75922, 2.94088, 1.39626, 5.06145,
                                               2.40855, 3.99680])
    np.testing.assert_allclose(robot.q_lower, [-2.94088, -2.50455, -2.94088, -2.15548,
                                               -5.06145, -1.53589, -3.99680])
    np.testing.assert_allclose(robot.v_max, [3.1416] * 4 + [6.9813] * 3)
    assert robot.limit_sources["a_max"] == dict.fromkeys(YUMI_JOINTS, "urdf")


def test_yumi_defaults(robots):
    robot = robots["yumi_left"]
    assert robot.actuated == YUMI_JOINTS[:4]
    assert robot.n == 4
    assert robot.held == dict.fromkeys(YUMI_JOINTS[4:], 0.0)
    assert robot.ee_frame == "gripper_l_base"
    np.testing.assert_allclose(robot.a_max, [6.0] * 4)


@pytest.mark.parametrize("actuated", [YUMI_JOINTS[:4], YUMI_JOINTS], ids=["4 joints", "7"])
def test_yumi_acceleration_limits_keep_tcp_within_11(actuated):
    """sum_i |J_i(q)| a_max_i, which bounds |J qdd|, stays under the product's 11 m/s^2."""
    robot = load_robot("yumi_left", actuated, capsules=())
    rng = np.random.default_rng(5)
    worst = max(np.linalg.norm(robot.ee_jacobian(_random_q(robot, rng)), axis=0) @ robot.a_max
                for _ in range(1000))
    assert worst <= 11.0


def test_yumi_named_configurations_for_pick_and_place(robots):
    robot = robots["yumi_left"]
    named = robot.named_configurations
    assert set(named) == {"pick", "place", "home"}
    for q in named.values():
        assert q.shape == (4,)
        assert robot.within_limits(q)
        P0, P1, radii = robot.capsule_endpoints(q)
        assert np.min(np.minimum(P0[:, 2], P1[:, 2]) - radii) > 0.0  # above the table top
    pick, place = robot.ee_position(named["pick"]), robot.ee_position(named["place"])
    assert 0.2 <= np.linalg.norm(pick - place) <= 0.35
    assert pick[0] > 0.2 and place[0] > 0.2  # in front of the robot's base plate


def test_yumi_file_is_readable_by_yourdfpy():
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(_REGISTRY["yumi_left"].urdf()), load_meshes=False)
    assert urdf.actuated_joint_names == list(YUMI_JOINTS)


# --------------------------------------------------------------------------- loader


def test_available_robots():
    assert set(available_robots()) >= {"yumi_left", "panda", "ur5"}


def test_panda_and_ur5_from_example_robot_data(robots):
    panda, ur5 = robots["panda"], robots["ur5"]
    assert panda.n == 7 and panda.ee_frame == "panda_hand_tcp"
    assert panda.held == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    np.testing.assert_allclose(panda.a_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    assert set(panda.limit_sources["a_max"].values()) == {"default"}
    assert "default" in panda.named_configurations
    assert ur5.n == 6 and ur5.ee_frame == "tool0"
    np.testing.assert_allclose(ur5.v_max, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])


def test_user_limits_override_file_and_defaults():
    robot = load_robot("yumi_left", a_max={"joint_2_l": 3.0}, v_max=1.0, capsules=())
    np.testing.assert_allclose(robot.a_max, [6.0, 3.0, 6.0, 6.0])
    np.testing.assert_allclose(robot.v_max, [1.0] * 4)
    assert robot.limit_sources["a_max"]["joint_2_l"] == "user"
    assert robot.limit_sources["a_max"]["joint_1_l"] == "urdf"
    with pytest.raises(RobotModelError, match="one per actuated joint"):
        load_robot("yumi_left", a_max=[1.0, 2.0], capsules=())


def test_fixed_joints_are_held(robots):
    robot = load_robot("yumi_left", fixed={"joint_5_l": 0.5}, capsules=())
    q_full = robot.q_full(np.array([0.1, -0.2, 0.3, 0.4]))
    np.testing.assert_allclose(q_full, [0.1, -0.2, 0.3, 0.4, 0.0, 0.5, 0.0])
    assert not np.allclose(robot.ee_position(np.zeros(4)), robots["yumi_left"].ee_position(
        np.zeros(4)))


def _write(tmp_path, text, name="robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_bad_robot_files_raise_with_useful_text(tmp_path):
    with pytest.raises(RobotModelError, match="no URDF file at .*nowhere.urdf"):
        load_robot(tmp_path / "nowhere.urdf")
    with pytest.raises(RobotModelError, match="no robot named 'yumi_right'.*yumi_left"):
        load_robot("yumi_right")
    broken = _write(tmp_path, "<robot name='x'><link name='a'></robot>", "broken.urdf")
    with pytest.raises(RobotModelError, match="not well-formed XML.*line 1"):
        load_robot(broken)
    not_urdf = _write(tmp_path, "<sdf><model/></sdf>", "model.urdf")
    with pytest.raises(RobotModelError, match="needs <robot>"):
        load_robot(not_urdf)
    orphan = _write(tmp_path, small_urdf().replace(
        '<parent link="b"/>', '<parent link="missing"/>'), "orphan.urdf")
    with pytest.raises(RobotModelError, match="Pinocchio could not build"):
        load_robot(orphan, a_max=1.0)
    with pytest.raises(RobotModelError, match="'joint_9_l' does not exist.*joint_1_l"):
        load_robot("yumi_left", ["joint_1_l", "joint_9_l"])
    with pytest.raises(RobotModelError, match="fixed joint"):
        load_robot("yumi_left", ["joint_1_l", "gripper_l_joint"])
    with pytest.raises(RobotModelError, match="frame 'tcp' does not exist.*gripper_l_base"):
        load_robot("yumi_left", ee_frame="tcp")
    with pytest.raises(RobotModelError, match="'elbow' does not exist"):
        load_robot("yumi_left", fixed={"elbow": 0.1})
    with pytest.raises(RobotModelError, match="link 'nolink'|frame 'nolink'"):
        load_robot("yumi_left", capsules=[("nolink", [0, 0, 0], [0, 0, 1], 0.1)])


def test_acceleration_limits_from_file_user_or_a_clear_error(tmp_path):
    with_accel = _write(tmp_path, small_urdf(accel='acceleration="2.5"'))
    with pytest.raises(RobotModelError, match=r"no a_max .*\['j1'\].*Pass a_max="):
        load_robot(with_accel)
    robot = load_robot(with_accel, a_max={"j1": 4.0})
    np.testing.assert_allclose(robot.a_max, [4.0, 2.5])
    assert robot.limit_sources["a_max"] == {"j1": "user", "j2": "urdf"}
    assert robot.ee_frame == "c"
    assert len(robot.capsules) == 2  # no geometry: joint-origin segments
    assert all(c.source.startswith("joint-segment") for c in robot.capsules)


def test_user_capsules_replace_the_fit(robots):
    caps = [("link_2_l", [0, 0, 0], [0, 0.1, 0], 0.05),
            LinkCapsule(robots["yumi_left"].model.getFrameId("link_4_l"), "link_4_l",
                        np.zeros(3), [0.1, 0, 0], 0.04)]
    robot = load_robot("yumi_left", capsules=caps)
    assert [c.link for c in robot.capsules] == ["link_2_l", "link_4_l"]
    assert robot.capsules[0].source == "user"


# --------------------------------------------------------------------------- capsules


def test_capsule_counts_stay_small(robots):
    assert len(robots["yumi_left"].capsules) == 4
    assert len(load_robot("yumi_left", YUMI_JOINTS).capsules) == 6  # flange disc merged
    assert len(robots["panda"].capsules) == 7  # hand and fingers ride on link 7
    assert len(robots["ur5"].capsules) == 6
    for robot in robots.values():
        assert len(robot.capsules) <= robot.n


@pytest.mark.parametrize("name", ["yumi_left", "panda", "ur5"])
def test_capsules_cover_joint_origins_and_collision_geometry(robots, name):
    robot = robots[name]
    root = ET.parse(robot.source).getroot()
    package_roots = _REGISTRY[name].package_roots()
    balls, _ = collision_balls(root, robot.source.parent, package_roots)
    moving = {robot.model.frames[c.frame_id].parentJoint for c in robot.capsules}
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = _random_q(robot, rng)
        P0, P1, radii = robot.capsule_endpoints(q)

        def inside(p, r=0.0, P0=P0, P1=P1, radii=radii):
            return any(_segment_distance(p, a, b) + r <= R + 1e-9
                       for a, b, R in zip(P0, P1, radii, strict=True))

        for jid in robot.selection.joint_ids:
            origin = robot.frame_placement(q, robot.model.names[jid]).translation
            assert inside(origin), f"joint origin {robot.model.names[jid]}"
        assert inside(robot.ee_position(q)), "end effector"
        for link, (centers, rs) in balls.items():
            fid = robot.model.getFrameId(link)
            joint = robot.model.frames[fid].parentJoint
            while joint not in moving and joint != 0:
                joint = robot.model.parents[joint]
            if joint == 0:
                continue  # fixed to the world: not a control capsule
            M = robot.frame_placement(q, fid)
            for c, r in zip(centers @ M.rotation.T + M.translation, rs, strict=True):
                assert inside(c, r), f"collision geometry of {link}"


def test_capsule_endpoints_numeric_symbolic_and_jacobians_agree(robots):
    robot = robots["ur5"]
    q = np.array([0.3, -1.2, 1.0, 0.2, 0.5, -0.4])
    P0, P1, radii = robot.capsule_endpoints(q)
    S0, S1 = (np.array(x).T for x in robot.casadi_capsule_endpoints()(q))
    np.testing.assert_allclose(S0, P0, atol=1e-12)
    np.testing.assert_allclose(S1, P1, atol=1e-12)
    assert radii.shape == (len(robot.capsules),)
    J0, J1 = robot.capsule_jacobians(q)
    h = 1e-6
    for i, e in enumerate(np.eye(robot.n)):
        A0, A1, _ = robot.capsule_endpoints(q + h * e)
        B0, B1, _ = robot.capsule_endpoints(q - h * e)
        np.testing.assert_allclose(J0[:, :, i], (A0 - B0) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(J1[:, :, i], (A1 - B1) / (2 * h), atol=1e-7)


def test_fit_capsule_of_two_balls_is_their_hull():
    p0, p1, r = fit_capsule(np.array([[0, 0, 0], [0, 0, 1.0]]), np.array([0.1, 0.1]))
    ends = sorted([tuple(np.round(p0, 6)), tuple(np.round(p1, 6))])
    assert ends == [(0, 0, 0), (0, 0, 1)]
    assert abs(r - 0.1) < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-1, 1)] * 3, st.floats(0, 0.3)), min_size=1, max_size=12))
def test_fit_capsule_covers_every_ball(balls):
    centers = np.array([b[:3] for b in balls])
    radii = np.array([b[3] for b in balls])
    p0, p1, r = fit_capsule(centers, radii)
    for c, rc in zip(centers, radii, strict=True):
        assert _segment_distance(c, p0, p1) + rc <= r + 1e-9
    # never worse than the bounding sphere about the centroid
    bound = np.max(np.linalg.norm(centers - centers.mean(0), axis=1) + radii)
    assert r <= bound + 1e-9



def test_without_readable_meshes_capsules_fall_back_to_joint_segments(monkeypatch):
    import robots.capsule_fit as capsule_fit

    monkeypatch.setattr(capsule_fit, "_mesh_points", lambda path, scale: None)
    with pytest.warns(RuntimeWarning, match="not readable"):
        robot = load_robot("ur5")
    assert len(robot.capsules) == 6
    assert all("joint-segment" in c.source for c in robot.capsules)
    q = np.array([0.3, -1.2, 1.0, 0.2, 0.5, -0.4])
    P0, P1, radii = robot.capsule_endpoints(q)
    for jid in robot.selection.joint_ids:
        origin = robot.frame_placement(q, robot.model.names[jid]).translation
        assert min(_segment_distance(origin, a, b) - r
                   for a, b, r in zip(P0, P1, radii, strict=True)) <= 1e-9


def test_visual_geometry_through_yourdfpy():
    from robots.visual import visual_geometry

    yumi = visual_geometry(load_robot("yumi_left"))
    kinds = {s.kind for s in yumi}
    assert kinds <= {"box", "cylinder", "sphere"} and "cylinder" in kinds
    assert {"link_1_l", "link_2_l"} <= {s.link for s in yumi}
    panda = visual_geometry(load_robot("panda"))
    meshes = [s for s in panda if s.kind == "mesh"]
    assert meshes and all(s.mesh is not None and s.mesh.is_file() for s in meshes)


@pytest.mark.parametrize("name", ["yumi_left", "panda"])
def test_the_compiled_snapshot_gives_the_bits_of_the_virtual_machine(name):
    """The control loop's snapshot (capsule ends, their Jacobians, the end effector) is
    compiled where gcc is found; a record must not depend on that, so every field equals
    the virtual machine's to the last bit.  Sabotage: FUNCTION_FLAGS with -ffast-math,
    fails (seen)."""
    import dataclasses

    from robots.robot import _SnapshotFunction

    robot = load_robot(name)
    compiled, interpreted = _SnapshotFunction(robot), _SnapshotFunction(robot, compiled=False)
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        a, b = compiled(q), interpreted(q)
        for f in dataclasses.fields(a):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
