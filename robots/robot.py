"""A robot as the controller sees it: actuated joints, their limits, capsules, kinematics.

Everything takes ``q_act``, the values of the actuated joints only (rad, or m for
prismatic joints), in the order of :attr:`Robot.actuated`; the other joints are held at
fixed values (:attr:`Robot.held`). Positions are in the model's world frame, m.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from toolbox.buffers import bind_buffers
from toolbox.errors import DimensionError
from toolbox.kinematics import (
    JointSelection,
    SymbolicKinematics,
    actuated_limits,
    frame_id,
    point_jacobian,
)
from toolbox.reductions.compiled import compiled_or_interpreted

from .capsule_fit import LinkCapsule
from .errors import robot_model_errors

__all__ = ["Robot", "LinkCapsule", "KinematicSnapshot"]


@dataclass(frozen=True)
class KinematicSnapshot:
    """Everything the control loop reads from the kinematics at one configuration.

    P0, P1 (nc, 3) capsule ends, m; radii (nc,), m; J0, J1 (nc, 3, n) their position
    Jacobians, m/rad; ee_position (3,), m; ee_jacobian (3, n), m/rad.
    """

    P0: np.ndarray
    P1: np.ndarray
    radii: np.ndarray
    J0: np.ndarray
    J1: np.ndarray
    ee_position: np.ndarray
    ee_jacobian: np.ndarray


class Robot:
    """Kinematic robot with actuated joints, limits, control capsules and an end effector.

    Parameters
    ----------
    name : str
        Robot name.
    model : pinocchio.Model
        Full kinematic model.
    selection : JointSelection
        Actuated joints and held values of the others.
    v_max, a_max : numpy.ndarray
        Velocity (rad/s) and acceleration (rad/s^2) limits of the actuated joints, (n,).
    ee_frame : str
        End-effector frame name.
    capsules : tuple of LinkCapsule
        Control capsules, in their link frames.
    named_configurations : mapping of str to numpy.ndarray, optional
        Named ``q_act`` values (n,), rad.
    source : pathlib.Path, optional
        The robot description file.
    limit_sources : mapping, optional
        ``{"v_max": {joint: origin}, "a_max": {joint: origin}}``, origin being ``"urdf"``,
        ``"user"`` or ``"default"``.

    Attributes
    ----------
    q_lower, q_upper : numpy.ndarray
        Position limits (n,), rad (``-inf``/``inf`` for continuous joints).
    """

    def __init__(
        self,
        name: str,
        model: pin.Model,
        selection: JointSelection,
        *,
        v_max: np.ndarray,
        a_max: np.ndarray,
        ee_frame: str,
        capsules: tuple[LinkCapsule, ...] = (),
        named_configurations: Mapping[str, np.ndarray] | None = None,
        source: Path | None = None,
        limit_sources: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        self.name = name
        self.model = model
        self.data = model.createData()
        self.selection = selection
        self.actuated: tuple[str, ...] = selection.names
        self.n = selection.n
        self.q_lower, self.q_upper = actuated_limits(model, selection)
        self.v_max = self._vector(v_max, "v_max")
        self.a_max = self._vector(a_max, "a_max")
        self.ee_frame = ee_frame
        self.ee_frame_id = frame_id(model, ee_frame)
        self.capsules = tuple(capsules)
        self.named_configurations = {
            k: self._vector(v, f"named configuration {k!r}")
            for k, v in (named_configurations or {}).items()
        }
        self.source = source
        self.limit_sources = {k: dict(v) for k, v in (limit_sources or {}).items()}
        self._symbolic: SymbolicKinematics | None = None
        self._capsule_function: ca.Function | None = None
        self._snapshot: _SnapshotFunction | None = None

    def _vector(self, value: np.ndarray, what: str) -> np.ndarray:
        out = np.array(value, dtype=float).reshape(-1)
        if out.shape != (self.n,):
            raise DimensionError(f"{what} must have {self.n} entries, got {out.size}")
        out.setflags(write=False)
        return out

    def __repr__(self) -> str:
        return (f"Robot({self.name!r}, actuated={list(self.actuated)}, "
                f"ee_frame={self.ee_frame!r}, capsules={len(self.capsules)})")

    # ------------------------------------------------------------------ configurations

    @property
    def held(self) -> Mapping[str, float]:
        """Values at which the non-actuated joints are held, rad or m."""
        return self.selection.held

    def q_full(self, q_act: np.ndarray) -> np.ndarray:
        """Full Pinocchio configuration (``model.nq``) from ``q_act`` (n,), rad."""
        return self.selection.q_full(self.model, q_act)

    def q_act(self, q_full: np.ndarray) -> np.ndarray:
        """Actuated joint values (n,), rad, read from a full configuration."""
        return self.selection.q_act(self.model, q_full)

    def within_limits(self, q_act: np.ndarray, tol: float = 0.0) -> bool:
        """True when every actuated joint is inside its position limits (``tol`` in rad)."""
        q_act = np.asarray(q_act, dtype=float)
        return bool(np.all(q_act >= self.q_lower - tol) and np.all(q_act <= self.q_upper + tol))

    # ------------------------------------------------------------------ numeric kinematics

    def _frame(self, frame: int | str) -> int:
        with robot_model_errors():
            return frame_id(self.model, frame) if isinstance(frame, str) else int(frame)

    def frame_placement(self, q_act: np.ndarray, frame: int | str) -> pin.SE3:
        """World placement of a frame (rotation, translation in m)."""
        fid = self._frame(frame)
        pin.framesForwardKinematics(self.model, self.data, self.q_full(q_act))
        return self.data.oMf[fid].copy()

    def point_position(
        self, q_act: np.ndarray, frame: int | str, p_local: np.ndarray
    ) -> np.ndarray:
        """World position (3,), m, of a point given in a frame's coordinates (3,), m."""
        return self.frame_placement(q_act, frame).act(np.asarray(p_local, dtype=float))

    def point_jacobian(
        self, q_act: np.ndarray, frame_id: int | str, p_world: np.ndarray
    ) -> np.ndarray:
        """Position Jacobian (3, n), m/rad, of a point rigidly attached to a frame.

        ``p_world`` is the point's world position at ``q_act`` (3,), m; the columns are
        the actuated joints only.
        """
        return point_jacobian(self.model, self.data, self.q_full(q_act), self._frame(frame_id),
                              p_world, self.selection.idx_v)

    def ee_position(self, q_act: np.ndarray) -> np.ndarray:
        """End-effector position (3,), m."""
        return self.frame_placement(q_act, self.ee_frame_id).translation.copy()

    def ee_jacobian(self, q_act: np.ndarray) -> np.ndarray:
        """End-effector position Jacobian (3, n), m/rad."""
        return self.point_jacobian(q_act, self.ee_frame_id, self.ee_position(q_act))

    # ------------------------------------------------------------------ capsules

    def capsule_endpoints(self, q_act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World end points and radii of the control capsules.

        Returns
        -------
        P0, P1 : numpy.ndarray
            Segment ends, (nc, 3), m.
        radii : numpy.ndarray
            (nc,), m.
        """
        pin.forwardKinematics(self.model, self.data, self.q_full(q_act))
        P0, P1 = np.empty((len(self.capsules), 3)), np.empty((len(self.capsules), 3))
        for k, cap in enumerate(self.capsules):
            M = pin.updateFramePlacement(self.model, self.data, cap.frame_id)
            P0[k], P1[k] = M.act(cap.p0), M.act(cap.p1)
        return P0, P1, np.array([c.radius for c in self.capsules])

    def capsule_jacobians(self, q_act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position Jacobians of the capsule end points, each (nc, 3, n), m/rad."""
        P0, P1, _ = self.capsule_endpoints(q_act)
        J0 = np.array([self.point_jacobian(q_act, c.frame_id, p)
                       for c, p in zip(self.capsules, P0, strict=True)]).reshape(-1, 3, self.n)
        J1 = np.array([self.point_jacobian(q_act, c.frame_id, p)
                       for c, p in zip(self.capsules, P1, strict=True)]).reshape(-1, 3, self.n)
        return J0, J1

    def snapshot(self, q_act: np.ndarray) -> KinematicSnapshot:
        """Capsules, their end-point Jacobians and the end effector in one evaluation.

        The same numbers as :meth:`capsule_endpoints`, :meth:`capsule_jacobians`,
        :meth:`ee_position` and :meth:`ee_jacobian` (to rounding), from the generated CasADi
        kinematics evaluated through a preallocated buffer: the control loop needs all of
        them every step, and this costs a few microseconds instead of a fraction of a ms.
        """
        if self._snapshot is None:
            self._snapshot = _SnapshotFunction(self)
        return self._snapshot(np.asarray(q_act, dtype=float))

    # ------------------------------------------------------------------ symbolic kinematics

    def casadi_kinematics(self) -> SymbolicKinematics:
        """CasADi SX kinematics of the actuated joints (built once, then cached)."""
        if self._symbolic is None:
            with robot_model_errors():
                self._symbolic = SymbolicKinematics(self.model, self.selection, self.name)
        return self._symbolic

    def casadi_capsule_endpoints(self) -> ca.Function:
        """``(q_act) -> (P0 (3, nc), P1 (3, nc))``: capsule ends in the world, m (cached)."""
        if self._capsule_function is None:
            kin = self.casadi_kinematics()
            frames = [c.frame_id for c in self.capsules]
            P0 = kin.points("p0", frames, np.array([c.p0 for c in self.capsules]).reshape(-1, 3))
            P1 = kin.points("p1", frames, np.array([c.p1 for c in self.capsules]).reshape(-1, 3))
            q = ca.SX.sym("q_act", self.n)
            self._capsule_function = ca.Function(
                f"{self.name}_capsule_endpoints", [q], [P0(q)[0], P1(q)[0]],
                ["q_act"], ["P0", "P1"])
        return self._capsule_function


def snapshot_points(robot: Robot) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(q, P, J)``: SX of the snapshot's points (columns: the capsules' start points,
    their end points, the end effector; m) and their Jacobians, in the snapshot's own
    expressions, so that a function of ``P`` alone gives the snapshot's numbers bit for
    bit (the audit evaluates positions only, many instants at once)."""
    kin = robot.casadi_kinematics()
    caps = robot.capsules
    frames = [c.frame_id for c in caps] * 2 + [robot.ee_frame_id]
    pts = np.array([c.p0 for c in caps] + [c.p1 for c in caps] + [np.zeros(3)])
    fun = kin.points("snapshot", frames, pts.reshape(-1, 3))
    P, J = fun(kin.q)
    return kin.q, P, J


class _SnapshotFunction:
    """Buffered CasADi evaluation of capsule ends, their Jacobians and the end effector,
    compiled where gcc is found (one build per robot, cached on disk; the virtual
    machine's bits: :func:`toolbox.reductions.compiled.compiled_or_interpreted`), on
    CasADi's virtual machine otherwise or with ``compiled=False``."""

    def __init__(self, robot: Robot, compiled: bool = True) -> None:
        caps = robot.capsules
        q, P, J = snapshot_points(robot)
        flat = ca.Function(f"{robot.name}_snapshot", [q], [ca.densify(ca.vertcat(ca.vec(P),
                                                                      ca.vec(J)))])
        if compiled:
            flat = compiled_or_interpreted(flat)
        self.nc, self.n = len(caps), robot.n
        self.radii = np.array([c.radius for c in caps])
        self._q = np.zeros(robot.n)
        self._out = np.zeros(int(flat.numel_out(0)))
        self._fun = flat  # keep the function alive with its buffer
        self._buf, self._trigger = bind_buffers(flat, (self._q,), (self._out,))

    def __call__(self, q_act: np.ndarray) -> KinematicSnapshot:
        self._q[:] = q_act
        self._trigger()
        k = 2 * self.nc + 1
        P = self._out[: 3 * k].reshape(k, 3)                 # column-major (3, k) -> rows
        J = self._out[3 * k:].reshape(self.n, 3 * k).T.reshape(k, 3, self.n)
        nc = self.nc
        return KinematicSnapshot(P[:nc].copy(), P[nc:2 * nc].copy(), self.radii,
                                 J[:nc].copy(), J[nc:2 * nc].copy(), P[-1].copy(),
                                 J[-1].copy())
