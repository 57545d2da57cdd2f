"""Human scenarios: a JSON description of a scripted motion, validated, and its states.

A scenario says where the person walks (pelvis waypoints), how the trunk leans, what the
arms do (keyframes: rest, a hand target, or joint angles), which speed and acceleration
bounds the controller may assume, and where the floor and the table are.  The format is
described in ``robots/human/README.md``; :func:`load_scenario` reads a library name or a
path, :func:`scenario_from_dict` takes the same content as a dict.  Every problem is
reported as a :class:`~robots.errors.ScenarioError` that names the entry and the fix.

A scenario answers one question, :meth:`Scenario.state`: the capsules of the person at time
``t`` and the velocities of their end points, in the robot base frame.  That is all a
controller may use; the future of the script is not part of a state.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.geometry import SweptCapsules, swept_capsules

from ..errors import ScenarioError
from .compiled import capsule_velocities
from .model import ARM_CAPSULES, ARM_JOINTS, JOINT_RANGES, REST_ARM, HumanModel, check_arm_angles
from .motion import KeyframeTrack

__all__ = [
    "HumanBounds",
    "HumanState",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_names",
    "LIBRARY",
    "PHYSICAL_LIMITS",
]

FloatArray = NDArray[np.float64]

LIBRARY = Path(__file__).parent / "scenarios"
FORMAT = "hmpc-human-scenario/1"

# Beyond these a "person" is running or throwing: not a coexistence scenario, and bounds
# that large would make every swept volume swallow the robot's workspace.
PHYSICAL_LIMITS = {"v_max_body": 2.5, "v_max_arms": 5.0, "a_max": 20.0}

# Time step (s) of the check that the script stays within its own bounds.
_CHECK_DT = 0.005
_FD_STEP = 1e-4
_FIRST_WINDOW_S = 2.0       # the windows of build_scenario(first_violation=True)

_TOP_KEYS = {"format", "name", "description", "notes", "duration", "floor_height", "table",
             "robot_base", "bounds", "pelvis", "torso", "arms"}
_DEFAULT_TABLE = {"height": 0.0, "x": [-0.3, 0.7], "y": [-0.7, 0.7]}


@dataclass(frozen=True)
class HumanBounds:
    """Bounds on the motion of every point of the person, assumed by the controller.

    Attributes
    ----------
    v_max_body : float
        Speed bound of pelvis, trunk and head (m/s); ISO/TS 15066 uses 1.6.
    v_max_arms : float
        Speed bound of upper arms, forearms and hands (m/s); ISO/TS 15066 uses 2.0.
    a_max : float
        Acceleration bound of every point (m/s^2).
    """

    v_max_body: float
    v_max_arms: float
    a_max: float

    def per_capsule(self, names: tuple[str, ...]) -> tuple[FloatArray, FloatArray]:
        """Speed bounds (m/s) and acceleration bounds (m/s^2) per capsule, shape (nc,)."""
        v = np.array([self.v_max_arms if n in ARM_CAPSULES else self.v_max_body for n in names])
        return v, np.full(len(names), self.a_max)


@dataclass(frozen=True)
class HumanState:
    """The person at one time (or at each of several times), in the robot base frame.

    Attributes
    ----------
    t : float or ndarray
        Time (s); with an array of times every field below gains that leading shape.
    P0, P1 : ndarray, shape (..., nc, 3)
        Capsule axis end points (m).
    V0, V1 : ndarray, shape (..., nc, 3)
        Their velocities (m/s).
    radii : ndarray, shape (nc,)
        Capsule radii (m).
    names : tuple of str
        Capsule names (``pelvis``, ``torso``, ``head``, ``upper_arm_l``, ...).
    v_max, a_max : ndarray, shape (nc,)
        Speed (m/s) and acceleration (m/s^2) bounds of each capsule's points.
    """

    t: float | FloatArray
    P0: FloatArray
    P1: FloatArray
    V0: FloatArray
    V1: FloatArray
    radii: FloatArray
    names: tuple[str, ...]
    v_max: FloatArray
    a_max: FloatArray

    def at(self, i: int) -> HumanState:
        """The ``i``-th instant of a state evaluated at an array of times (one call of
        :meth:`Scenario.state` for several instants is several times faster than one
        call per instant)."""
        if np.ndim(self.t) == 0:
            raise ScenarioError("HumanState.at(i) needs a state of several times: call "
                                "scenario.state(array_of_times)")
        return HumanState(float(np.asarray(self.t)[i]), self.P0[i], self.P1[i], self.V0[i],
                          self.V1[i], self.radii, self.names, self.v_max, self.a_max)

    def swept(self, horizon: float) -> SweptCapsules:
        """Capsules containing the person over the next ``horizon`` seconds (see
        :func:`toolbox.geometry.swept_capsules`)."""
        return swept_capsules(self.P0, self.P1, self.V0, self.V1, self.radii, horizon,
                              self.v_max, self.a_max)


@dataclass(frozen=True)
class _Table:
    height: float
    x: tuple[float, float]
    y: tuple[float, float]


@dataclass
class Scenario:
    """A validated, scripted human motion.  Build with :func:`load_scenario`.

    Attributes
    ----------
    name, description : str
        Identification.
    duration : float
        Length of the scenario (s); it runs over ``[0, duration]``.
    bounds : HumanBounds
        Speed and acceleration bounds the controller may assume (the script obeys them).
    model : HumanModel
        The capsule chain, with the floor height of the scene frame.
    base_xyz, base_yaw : ndarray (3,), float
        Pose of the robot base in the scene frame of the file (m, rad); states are
        returned in the base frame.
    table_scene : _Table
        Table height and axis-aligned footprint in the scene frame (m).
    spec : dict
        The scenario content as read.
    checked_until_s : float
        The motion is checked against its bounds over ``[0, checked_until_s]`` (s): the
        whole script (inf) for a scenario file; its duration for a random scenario, whose
        script runs on past it (:func:`robots.human.random_scenario`).
    """

    name: str
    description: str
    duration: float
    bounds: HumanBounds
    model: HumanModel
    base_xyz: FloatArray
    base_yaw: float
    table_scene: _Table
    spec: dict[str, Any] = field(repr=False)
    _pelvis: KeyframeTrack = field(repr=False)
    _torso: KeyframeTrack = field(repr=False)
    _arms: dict[str, KeyframeTrack] = field(repr=False)
    checked_until_s: float = float("inf")

    @property
    def floor_height(self) -> float:
        """Floor height in the robot base frame (m)."""
        return self.model.floor_height - float(self.base_xyz[2])

    @property
    def table_height(self) -> float:
        """Height of the table surface in the robot base frame (m)."""
        return self.table_scene.height - float(self.base_xyz[2])

    def pose(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Human coordinates (..., 12) and their rates at times ``t`` (s), scene frame."""
        p, pd = self._pelvis(t)
        tr, trd = self._torso(t)
        al, ald = self._arms["left"](t)
        ar, ard = self._arms["right"](t)
        return (np.concatenate([p, tr, al, ar], axis=-1),
                np.concatenate([pd, trd, ald, ard], axis=-1))

    def _to_base(self, p: FloatArray, is_point: bool) -> FloatArray:
        c, s = np.cos(self.base_yaw), np.sin(self.base_yaw)
        Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        return (p - self.base_xyz if is_point else p) @ Rt.T

    def state(self, t: float | ArrayLike) -> HumanState:
        """The person at time ``t`` (s), in the robot base frame.

        Parameters
        ----------
        t : float or array_like
            Time (s), or an array of times (every output field then gains its shape).

        Returns
        -------
        HumanState
            Capsule end points, their velocities, radii, names and bounds.
        """
        q, qdot = self.pose(t)
        P0, P1, V0, V1 = self.model.capsules_and_velocities(q, qdot)
        radii = self.model.radii
        v_max, a_max = self.bounds.per_capsule(self.model.names)
        t_out = float(t) if np.ndim(t) == 0 else np.asarray(t, dtype=float)
        return HumanState(
            t_out, self._to_base(P0, True), self._to_base(P1, True),
            self._to_base(V0, False), self._to_base(V1, False),
            radii, self.model.names, v_max, a_max,
        )


# --------------------------------------------------------------------------------- parsing

def _fail(label: str, msg: str) -> ScenarioError:
    return ScenarioError(f"scenario {label!r}: {msg}")


def _number(label: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise _fail(label, f"{where} must be a finite number, got {value!r}")
    return float(value)


def _vector(label: str, where: str, value: Any, n: int) -> FloatArray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise _fail(label, f"{where} must be a list of {n} numbers, got {value!r}")
    return np.array([_number(label, f"{where}[{i}]", v) for i, v in enumerate(value)])


def _mapping(label: str, where: str, value: Any, required: set[str], allowed: set[str]) -> dict:
    if not isinstance(value, Mapping):
        raise _fail(label, f"{where} must be an object, got {type(value).__name__}")
    missing = sorted(required - set(value))
    if missing:
        raise _fail(label, f"{where} is missing the key(s) {missing}")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise _fail(label, f"{where} has unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return dict(value)


def _keyframes(label: str, where: str, value: Any, required: set[str], allowed: set[str],
               min_len: int = 1) -> list[dict]:
    if not isinstance(value, list) or len(value) < min_len:
        raise _fail(label, f"{where} must be a list of at least {min_len} keyframe(s)")
    frames = [_mapping(label, f"{where}[{i}]", f, required | {"time"}, allowed | {"time"})
              for i, f in enumerate(value)]
    times = [_number(label, f"{where}[{i}].time", f["time"]) for i, f in enumerate(frames)]
    for i in range(1, len(times)):
        if times[i] <= times[i - 1]:
            raise _fail(label, f"{where}[{i}].time = {times[i]} s is not after "
                               f"{where}[{i - 1}].time = {times[i - 1]} s: keyframe times "
                               "must increase strictly")
    return frames


def _parse_bounds(label: str, value: Any) -> HumanBounds:
    keys = set(PHYSICAL_LIMITS)
    b = _mapping(label, "bounds", value, keys, keys)
    out = {}
    for k in sorted(keys):
        v = _number(label, f"bounds.{k}", b[k])
        unit = "m/s^2" if k == "a_max" else "m/s"
        if v <= 0.0:
            raise _fail(label, f"bounds.{k} = {v} {unit} must be positive")
        if v > PHYSICAL_LIMITS[k]:
            raise _fail(label, f"bounds.{k} = {v} {unit} is beyond physical limits for a "
                               f"person sharing a workspace ({PHYSICAL_LIMITS[k]} {unit})")
        out[k] = v
    return HumanBounds(**out)


def _default_table(base_xyz: FloatArray, base_yaw: float) -> dict[str, Any]:
    """The default footprint placed at the robot base: its bounding box in the scene."""
    c, s = np.cos(base_yaw), np.sin(base_yaw)
    corners = np.array([[x, y] for x in _DEFAULT_TABLE["x"] for y in _DEFAULT_TABLE["y"]])
    scene = corners @ np.array([[c, s], [-s, c]]) + base_xyz[:2]
    return {"height": _DEFAULT_TABLE["height"] + base_xyz[2],
            "x": [scene[:, 0].min(), scene[:, 0].max()],
            "y": [scene[:, 1].min(), scene[:, 1].max()]}


def _parse_table(label: str, value: Any, floor: float, default: dict[str, Any]) -> _Table:
    t = _mapping(label, "table", value, set(), {"height", "x", "y"})
    t = {**default, **t}
    height = _number(label, "table.height", t["height"])
    x = _vector(label, "table.x", t["x"], 2)
    y = _vector(label, "table.y", t["y"], 2)
    if x[0] >= x[1] or y[0] >= y[1]:
        raise _fail(label, "table.x and table.y must be [min, max] ranges with min < max")
    if height <= floor + 0.3:
        raise _fail(label, f"table.height = {height} m must be well above the floor "
                           f"(floor_height = {floor} m)")
    return _Table(height, (float(x[0]), float(x[1])), (float(y[0]), float(y[1])))


def _unwrap(headings: list[float]) -> list[float]:
    # Each heading is taken modulo 2 pi closest to the previous one: the person turns the
    # short way, and a user may write -pi/2 after pi without a full spin.
    out = [headings[0]]
    for h in headings[1:]:
        out.append(out[-1] + (h - out[-1] + np.pi) % (2.0 * np.pi) - np.pi)
    return out


def _parse_pelvis(label: str, value: Any) -> KeyframeTrack:
    frames = _keyframes(label, "pelvis", value, {"xy", "heading"}, {"xy", "heading"})
    times = [float(f["time"]) for f in frames]
    xy = [_vector(label, f"pelvis[{i}].xy", f["xy"], 2) for i, f in enumerate(frames)]
    heading = _unwrap([_number(label, f"pelvis[{i}].heading", f["heading"])
                       for i, f in enumerate(frames)])
    return KeyframeTrack(times, [[*p, h] for p, h in zip(xy, heading, strict=True)])


def _parse_torso(label: str, value: Any) -> KeyframeTrack:
    if value is None:
        return KeyframeTrack([0.0], [[0.0]])
    frames = _keyframes(label, "torso", value, {"pitch"}, {"pitch"})
    lo, hi = JOINT_RANGES["torso_pitch"]
    pitch = []
    for i, f in enumerate(frames):
        p = _number(label, f"torso[{i}].pitch", f["pitch"])
        if not lo <= p <= hi:
            raise _fail(label, f"torso[{i}].pitch = {p} rad is outside the human range "
                               f"[{lo}, {hi}] rad")
        pitch.append([p])
    return KeyframeTrack([float(f["time"]) for f in frames], pitch)


def _arm_pose(label: str, where: str, frame: dict, side: str, model: HumanModel,
              body: FloatArray) -> FloatArray:
    kinds = [k for k in ("rest", "target", "joints") if k in frame]
    if len(kinds) != 1:
        raise _fail(label, f"{where} needs exactly one of 'rest', 'target', 'joints', "
                           f"got {kinds or 'none'}")
    kind = kinds[0]
    if kind == "rest":
        if frame["rest"] is not True:
            raise _fail(label, f"{where}.rest must be true")
        return REST_ARM.copy()
    if kind == "target":
        target = _vector(label, f"{where}.target", frame["target"], 3)
        try:
            return model.arm_angles_for_target(body, side, target)
        except ScenarioError as err:
            raise _fail(label, f"{where}: {err}") from None
    joints = frame["joints"]
    if isinstance(joints, Mapping):
        joints = [_mapping(label, f"{where}.joints", joints, set(ARM_JOINTS),
                           set(ARM_JOINTS))[j] for j in ARM_JOINTS]
    angles = _vector(label, f"{where}.joints", joints, 4)
    try:
        check_arm_angles(angles, where)
    except ScenarioError as err:
        raise _fail(label, str(err)) from None
    return angles


def _parse_arms(label: str, value: Any, model: HumanModel, pelvis: KeyframeTrack,
                torso: KeyframeTrack) -> dict[str, KeyframeTrack]:
    arms = _mapping(label, "arms", value if value is not None else {}, set(), {"left", "right"})
    tracks = {}
    for side in ("left", "right"):
        if side not in arms:
            tracks[side] = KeyframeTrack([0.0], [REST_ARM])
            continue
        where = f"arms.{side}"
        frames = _keyframes(label, where, arms[side], set(), {"rest", "target", "joints"})
        times = np.array([float(f["time"]) for f in frames])
        p, _ = pelvis(times)
        tr, _ = torso(times)
        poses = []
        for i, f in enumerate(frames):
            body = np.concatenate([p[i], tr[i], REST_ARM, REST_ARM])
            poses.append(_arm_pose(label, f"{where}[{i}]", f, side, model, body))
        tracks[side] = KeyframeTrack(times, poses)
    return tracks


# ------------------------------------------------------------------------------ validation

def _check_bounds(label: str, sc: Scenario, t_end: float, window: float | None = None,
                  compiled: bool = True) -> None:
    """The script must obey the bounds it declares, or the controller's swept volumes lie:
    checked over [0, ``t_end``], the whole script (a run may outlast ``duration``).

    The error names the worst instant of the grid; with ``window`` (s) the grid is
    checked in windows of that length in turn and the first window with a violation
    raises, naming its worst instant: the same grid and the same verdict (every instant
    is evaluated as in one call: tests/test_human.py), sooner for a script that fails
    early (the random generator, which only retries slower timings).  ``compiled``: the
    velocities from :mod:`robots.human.compiled` (the default), else from ``sc.state``
    (the reference; the same verdict, tests/test_human_compiled.py)."""
    t = np.arange(0.0, t_end + _CHECK_DT / 2, _CHECK_DT)
    v_max, a_max = sc.bounds.per_capsule(sc.model.names)
    step = t.size if window is None else max(1, int(round(window / _CHECK_DT)))
    for k in range(0, t.size, step):
        _check_bounds_on(label, sc, t[k:k + step], v_max, a_max, compiled)


def _end_point_velocities(sc: Scenario, t: np.ndarray, compiled: bool = True):
    """Velocities (m/s) of the capsule axis ends at ``t``, ``t + h`` and ``t - h``: three
    pairs ``(V0, V1)`` of arrays (k, 9, 3).  ``compiled``: from the script's coordinates
    through :mod:`robots.human.compiled` (scene frame, about 10 times faster); else from
    ``sc.state`` (robot base frame), the reference.  Both frames give the same norms."""
    if not compiled:
        return [(s.V0, s.V1) for s in (sc.state(t), sc.state(t + _FD_STEP),
                                        sc.state(t - _FD_STEP))]
    q, qdot = sc.pose(np.concatenate([t, t + _FD_STEP, t - _FD_STEP]))
    V0, V1 = capsule_velocities(sc.model.body)(q, qdot)
    k = t.size
    return [(V0[i * k:(i + 1) * k], V1[i * k:(i + 1) * k]) for i in range(3)]


def _check_bounds_on(label: str, sc: Scenario, t: np.ndarray, v_max, a_max,
                     compiled: bool = True) -> None:
    now, ahead, behind = _end_point_velocities(sc, t, compiled)
    for e, end in enumerate(("axis start", "axis end")):
        V, Va, Vb = now[e], ahead[e], behind[e]
        speed = np.linalg.norm(V, axis=-1)
        acc = np.linalg.norm(Va - Vb, axis=-1) / (2.0 * _FD_STEP)
        # Between samples the speed can exceed the sampled maximum by at most a_max dt / 2.
        for qty, val, lim, unit, extra in (("speed", speed, v_max, "m/s", a_max * _CHECK_DT / 2),
                                            ("acceleration", acc, a_max, "m/s^2", 0.0)):
            excess = val + extra - lim
            if np.max(excess) > 0.0:
                k, j = np.unravel_index(np.argmax(excess), excess.shape)
                grid = (f" ({val[k, j] + extra[j]:.3f} {unit} allowing for the "
                        f"{_CHECK_DT * 1e3:.0f} ms check grid)" if qty == "speed" else "")
                raise _fail(label, (
                    f"the {sc.model.names[j]} ({end}) {qty} reaches {val[k, j]:.3f} {unit} at "
                    f"t = {t[k]:.2f} s{grid}, above the bound {lim[j]:.3f} {unit} the "
                    "controller assumes: spread the keyframes further apart in time or raise "
                    "the bound"))


def _check_table(label: str, sc: Scenario, t_end: float) -> None:
    t = np.arange(0.0, t_end + _CHECK_DT / 2, _CHECK_DT)
    q, _ = sc.pose(t)
    tb = sc.table_scene
    dx = np.maximum(np.maximum(tb.x[0] - q[:, 0], q[:, 0] - tb.x[1]), 0.0)
    dy = np.maximum(np.maximum(tb.y[0] - q[:, 1], q[:, 1] - tb.y[1]), 0.0)
    gap = np.hypot(dx, dy) - sc.model.body.torso_radius
    if np.min(gap) < 0.0:
        k = int(np.argmin(gap))
        raise _fail(label, f"at t = {t[k]:.2f} s the pelvis at {np.round(q[k, :2], 3).tolist()} "
                           "puts the trunk inside the table footprint: keep the pelvis at "
                           f"least {sc.model.body.torso_radius} m from the table")


def scenario_from_dict(spec: Mapping[str, Any], name: str | None = None) -> Scenario:
    """Validate a scenario description and build it.

    Parameters
    ----------
    spec : mapping
        The content of a scenario file (see ``robots/human/README.md``).
    name : str, optional
        Name to use when ``spec`` has none.

    Raises
    ------
    ScenarioError
        On any missing or unknown key, bad number, non-increasing time, unreachable target,
        pose outside the human range of motion, bound beyond physical limits, or a script
        that moves faster or accelerates harder than its own bounds.
    """
    return build_scenario(spec, name)


def build_scenario(spec: Mapping[str, Any], name: str | None = None,
                   check_until: float | None = None,
                   first_violation: bool = False) -> Scenario:
    """:func:`scenario_from_dict`, with the bounds and the table checked over
    ``[0, check_until]`` (s) only when ``check_until`` is given (the random generator's
    duration); None checks the whole script.  ``first_violation``: a script above its
    bounds fails at the first 2 s window that shows it (the same verdict, sooner; the
    message names that window's worst instant, not the script's)."""
    label = str(spec.get("name", name or "<dict>")) if isinstance(spec, Mapping) else "<?>"
    spec = _mapping(label, "the scenario", spec, {"bounds", "pelvis"}, _TOP_KEYS)
    if "format" in spec and spec["format"] != FORMAT:
        raise _fail(label, f"format {spec['format']!r} is not {FORMAT!r}")
    bounds = _parse_bounds(label, spec["bounds"])
    base = _mapping(label, "robot_base", spec.get("robot_base", {}), set(), {"xyz", "yaw"})
    base_xyz = _vector(label, "robot_base.xyz", base.get("xyz", [0.0, 0.0, 0.0]), 3)
    base_yaw = _number(label, "robot_base.yaw", base.get("yaw", 0.0))
    floor = _number(label, "floor_height", spec.get("floor_height", base_xyz[2] - 0.9))
    if not -1.5 <= floor - base_xyz[2] <= -0.3:
        raise _fail(label, f"floor_height = {floor} m: the floor must be 0.3 to 1.5 m below "
                           f"the robot base (at z = {base_xyz[2]} m), a robot on a table")
    table = _parse_table(label, spec.get("table", {}), floor, _default_table(base_xyz, base_yaw))
    model = HumanModel(floor_height=floor)
    pelvis = _parse_pelvis(label, spec["pelvis"])
    torso = _parse_torso(label, spec.get("torso"))
    arms = _parse_arms(label, spec.get("arms"), model, pelvis, torso)
    last = max(float(np.max(tr.times)) for tr in (pelvis, torso, *arms.values()))
    duration = _number(label, "duration", spec.get("duration", last))
    if duration <= 0.0:
        raise _fail(label, f"duration = {duration} s must be positive")
    # after its last keyframe the pose holds; before it, the script moves whatever the
    # duration says, and a run can last longer than the duration: check it all
    t_end = max(duration, last) if check_until is None else float(check_until)
    sc = Scenario(label, str(spec.get("description", "")), duration, bounds, model, base_xyz,
                  base_yaw, table, dict(spec), pelvis, torso, arms,
                  float("inf") if check_until is None else t_end)
    _check_table(label, sc, t_end)
    _check_bounds(label, sc, t_end, _FIRST_WINDOW_S if first_violation else None)
    return sc


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``robots/human/scenarios``."""
    return sorted(p.stem for p in LIBRARY.glob("*.json"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a library scenario by name (``"paper"``) or a scenario file by path.

    Raises
    ------
    ScenarioError
        If the name is unknown, the file is not valid JSON, or its content is invalid.
    """
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = LIBRARY / f"{name_or_path}.json"
        if not path.exists():
            raise ScenarioError(f"no scenario named {str(name_or_path)!r}; the library has "
                                f"{scenario_names()}, or give the path of a .json file")
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    try:
        spec = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid JSON: {err}") from None
    return scenario_from_dict(spec, name=path.stem)
