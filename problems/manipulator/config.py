"""Parameters of the manipulator instance, with the paper's values as defaults."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from toolbox.errors import ModelError

#: the values of ``ControllerConfig.corrective_limits``
CORRECTIVE_LIMITS = ("full", "task")


@dataclass(frozen=True)
class ControllerConfig:
    """Hybrid MPC of Casalino, Rocco and Prandini, and the shared task and safety settings.

    Attributes
    ----------
    Ts : float
        Sample time, s (paper: 0.05).
    N : int
        Horizon, stages (paper: 5).
    w_q : float
        Weight of ``||q_{k+i} - q_f||^2`` per stage (paper: W_q,i = 2 I).
    w_soft, w_hard : float
        Weights of the soft and hard mode binaries (paper: W_delta = blockdiag(I, 1.5 I)).
    w_f : float
        Weight of ``||f||^2``, (rad/s^2)^-2. The paper gives no figure; 0.05 makes a hard
        acceleration of 3 rad/s^2 on one joint cost 0.45, a third of a hard step's price,
        so that hard corrections stay as small as the safety rows allow (measured on the
        scripted scenarios against 1e-3 and 0.01, docs/reproduction.md).
    w_switch : float
        Weight of the switching (chattering) penalty (paper: 1).
    w_qd, w_qd_terminal : float
        Weights of ``||qd||^2`` at every stage and at the end of the horizon, (rad/s)^-2.
        Not in the paper (0 keeps its cost); 1 damps the hard corrections, which otherwise
        build up speed away from the target and take long to undo at the task speed.
    w_slack : float
        Price per metre of missing clearance in the recovery problem (solved only when
        the hard safety rows admit no solution).
    d_min : float
        Clearance kept between robot capsules and the human's swept volumes, m.
    pair_cutoff : float
        Capsule pairs farther than this get no safety row (no motion within the horizon
        can close it), m.
    max_pairs : int
        Safety rows per stage (the closest pairs first).
    v_task_scale, a_task_scale : float
        Fraction of the robot's velocity and acceleration limits given to the trajectory
        generator for the nominal task (a collaborative speed: 0.03 of YuMi's 3.14 rad/s
        makes each half of the pick and place take about 5 s, as the nominal stretches of
        the paper's Figs. 3 and 4); safety actions (hard acceleration, braking) may use
        the full limits.
    dodge_scale : float
        Fraction of the limits for the soft dodge trajectory.
    j_max : float
        Jerk limit of the trajectory generator, rad/s^3 (inf: acceleration-limited).
    csf_gain, csf_range, csf_gamma : float
        Kinetostatic safety field: gain (rad per unit field), distance where it vanishes
        (m), kinetic factor gamma >= 1.
    csf_null_space : bool
        Project the safety field onto the task's null space (eq. 4 as written) instead of
        applying it in the whole joint space.
    dodge_step : float
        Largest joint change towards q_ev, rad.
    task_step : float
        Clip of the Cartesian task step in q_ev, m.
    goal_tolerance : float
        Task complete at a goal when every joint is within this, rad, and at rest.
    rest_tolerance : float
        Joint speed below which the arm counts as at rest, rad/s.
    backend : str
        MIQP backend.
    compiled : bool
        Build the hybrid controller's per-step MIQPs (main and recovery) through compiled
        code: the MIQP data function compiled once per machine (cached on disk) and the
        presolve in C (``toolbox.mpc.HybridMPC(..., compiled=True)``; needs gcc).  The
        same MIQPs as the Python path (tests/test_compiled.py); with ``backend="cbnb"``
        it is the fast path of docs/benchmarks.md.
    time_budget : float
        Wall-clock time allowed for one MIQP solve, s, when ``realtime`` is set; beyond it
        the step falls back.  Its outcome depends on the machine and its load.
    node_budget : int
        Branch-and-bound nodes (DAQP's, or QPs of ``bnb``) allowed for one MIQP solve in
        simulation (``realtime`` off); beyond it the step falls back, as it does beyond
        ``time_budget`` in real time.  A count gives the same answer on any machine and
        load.  The default, 400, is the count a whole solve (presolve, search,
        certificate) gets through in the 0.04 s of ``time_budget`` on the 2-core machine
        of docs/benchmarks.md, at 0.1 ms per node (``python benchmarks/node_budget.py``
        measures it); the largest search seen on the scripted and random scenarios
        needed 59 nodes.
    realtime : bool
        Budget each MIQP solve by wall clock (``time_budget``), as a real controller
        must, instead of by nodes (``node_budget``, the default, for reproducible runs).
    human_horizon : float or None
        Horizon of the swept volumes, s (None: N Ts).
    one_step_objective : {"target", "nominal"}
        Objective of the ``one_step`` controller's avoidance step: the hybrid's own
        tracking, acceleration and velocity weights one step ahead (default: the myopic
        ablation of the hybrid), or the least correction of the nominal acceleration
        (a plain safety filter, which let the human's hand reach the arm in the
        repeated_reach scenario).
    corrective_limits : {"full", "task"}
        Joint velocity and acceleration limits of every corrective motion, the same for
        every controller: the hybrid's soft and hard modes (and its recovery and evasive
        fallbacks), the ``one_step`` avoidance step, and the ``scaling`` controller's
        slowing down and moving back along the path.  "full": the robot's limits
        (``v_max``, ``a_max``); "task": the nominal task's (``v_task_scale`` and
        ``a_task_scale`` of them), so that no controller moves faster than the nominal
        trajectory and the nominal task time is a true lower bound.  The nominal motion
        always has the task's limits; a braking stop (the last resort of every
        controller when nothing else is safe) always has the robot's full deceleration.
    stagewise_swept : bool
        Stage h keeps clear of the volume the human can reach by time h Ts (an extension
        of eq. 3: same frozen E, per-stage H); False is the paper's single volume over the
        whole horizon for every stage.
    braking_terminal : bool
        Add the braking terminal row (docs/safety.md, "The guarantee inside the MPC"): the
        state at stage N must be able to brake to rest (every joint at the robot's full
        deceleration, as the shield brakes) clear of the human's reachable occupancy, by
        ``d_min``, to first order in the frozen rows.  Implies the stage-wise reading of
        ``stagewise_swept`` (stage h against the occupancy at time h Ts).  Per-step MIQP:
        n + 1 more continuous variables and 3 n + ``max_pairs`` more rows, at stage N only.
        The ``gate_corrective`` gate does not look at this row (a closed gate with a
        violated row goes to the recovery MIQP, which has none).
    braking_first : bool
        Add the first-step braking row (docs/safety.md, "The first-step braking row"): the
        state the first command leads to must be able to brake to rest (the shield's
        braking, the robot's full deceleration) clear of the person's occupancy, by
        ``d_min``, to first order in the frozen rows: the shield's own condition inside
        the plan.  Also in the recovery MIQP (not slacked: when no first command can keep
        it, the controller brakes instead of its evasive step).  Its own rows against
        the occupancy one sample interval ahead, whatever ``stagewise_swept``.  Per-step
        MIQP: N more continuous variables (one per stage, zero after the first) and
        2 n + ``max_pairs`` more rows at stage 0.
    gate_corrective : bool
        Allow the soft and hard modes only in steps where the nominal sequence breaks a
        safety row (the paper: f enforces eq. 3 "in those cases when other modes
        cannot").  With the paper's weights in rad it changes nothing; with a strong
        tracking weight it keeps the hybrid from outrunning its nominal trajectory in
        free space.  The C control step of docs/export.md does not compute the gate.
    shield : bool
        Put the controller behind the verified fail-safe shield
        (:mod:`problems.manipulator.shield`, docs/safety.md "The verified shield"): a
        command is applied only if the robot can still brake to rest from where it leads,
        clear of the person's reachable occupancy; else the robot brakes.
    shield_margin : float
        Clearance the shield keeps between the braking robot and the occupancy, m.
    shield_reaction : float
        Age of the human measurement when the command takes effect, s (0 in the
        simulated loop, which applies each command at the instant of its measurement).
    shield_substeps : int
        Pieces per sample interval of the shield's sweep bound.
    """

    Ts: float = 0.05
    N: int = 5
    w_q: float = 2.0
    w_soft: float = 1.0
    w_hard: float = 1.5
    w_f: float = 0.05
    w_switch: float = 1.0
    w_slack: float = 1e3
    w_qd: float = 1.0
    w_qd_terminal: float = 0.0
    d_min: float = 0.05
    pair_cutoff: float = 0.6
    max_pairs: int = 10
    v_task_scale: float = 0.03
    a_task_scale: float = 0.05
    dodge_scale: float = 1.0
    j_max: float = float("inf")
    csf_gain: float = 0.05
    csf_range: float = 0.5
    csf_gamma: float = 1.5
    csf_null_space: bool = False
    dodge_step: float = 0.4
    task_step: float = 0.05
    goal_tolerance: float = 0.01
    rest_tolerance: float = 0.02
    backend: str = "daqp"
    compiled: bool = False
    time_budget: float = 0.04
    node_budget: int = 400
    realtime: bool = False
    human_horizon: float | None = None
    one_step_objective: str = "target"
    corrective_limits: str = "full"
    stagewise_swept: bool = False
    braking_terminal: bool = False
    braking_first: bool = False
    gate_corrective: bool = False
    shield: bool = False
    shield_margin: float = 0.02
    shield_reaction: float = 0.0
    shield_substeps: int = 5
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        _check_types(self)
        positive = ("Ts", "w_q", "pair_cutoff", "v_task_scale", "a_task_scale", "dodge_scale",
                    "goal_tolerance", "rest_tolerance", "time_budget", "csf_range")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ModelError(f"ControllerConfig.{name} must be > 0, got "
                                 f"{getattr(self, name)!r}")
        for name in ("w_soft", "w_hard", "w_f", "w_switch", "w_slack", "d_min", "csf_gain",
                     "w_qd", "w_qd_terminal", "shield_margin", "shield_reaction"):
            if not getattr(self, name) >= 0:
                raise ModelError(f"ControllerConfig.{name} must be >= 0, got "
                                 f"{getattr(self, name)!r}")
        if not isinstance(self.N, (int, np.integer)) or self.N < 1:
            raise ModelError(f"ControllerConfig.N must be a positive integer, got {self.N!r}")
        if not isinstance(self.max_pairs, (int, np.integer)) or self.max_pairs < 1:
            raise ModelError("ControllerConfig.max_pairs must be a positive integer")
        if self.shield_substeps < 1:
            raise ModelError("ControllerConfig.shield_substeps must be a positive integer "
                             f"(pieces per sample interval), got {self.shield_substeps!r}")
        if self.node_budget < 1:
            raise ModelError("ControllerConfig.node_budget must be a positive integer "
                             f"(branch-and-bound nodes per MIQP), got {self.node_budget!r}")
        if not self.d_min < self.pair_cutoff:
            raise ModelError(
                f"ControllerConfig.d_min = {self.d_min} m must be below pair_cutoff = "
                f"{self.pair_cutoff} m: capsule pairs farther than pair_cutoff get no safety "
                "row, so a clearance beyond it could never be kept; raise pair_cutoff too")
        if self.one_step_objective not in ("nominal", "target"):
            raise ModelError("ControllerConfig.one_step_objective must be 'nominal' or "
                             f"'target', got {self.one_step_objective!r}")
        if self.corrective_limits not in CORRECTIVE_LIMITS:
            raise ModelError("ControllerConfig.corrective_limits must be 'full' (the "
                             "robot's limits) or 'task' (the nominal task's), got "
                             f"{self.corrective_limits!r}")
        if self.csf_gamma < 1:
            raise ModelError("ControllerConfig.csf_gamma must be >= 1 (Polverini et al.)")
        for name in ("v_task_scale", "a_task_scale", "dodge_scale"):
            if getattr(self, name) > 1:
                raise ModelError(f"ControllerConfig.{name} is a fraction of the robot's limits "
                                 "and must be <= 1")
        for name in ("dodge_step", "task_step", "j_max"):
            if not getattr(self, name) > 0:
                raise ModelError(f"ControllerConfig.{name} must be > 0, got "
                                 f"{getattr(self, name)!r}")
        if self.human_horizon is not None and not (np.isfinite(self.human_horizon)
                                                   and self.human_horizon > 0):
            raise ModelError("ControllerConfig.human_horizon must be None (N Ts) or a time "
                             f"> 0 s, got {self.human_horizon!r}")
        from toolbox.backends import BACKENDS

        if self.backend not in BACKENDS:
            raise ModelError(f"ControllerConfig.backend {self.backend!r} is unknown; use one "
                             f"of {sorted(BACKENDS)}")

    @property
    def horizon_s(self) -> float:
        """Swept-volume horizon, s."""
        return self.human_horizon if self.human_horizon is not None else self.N * self.Ts

    def solve_limits(self) -> dict:
        """The budget of one MIQP solve as :meth:`toolbox.mpc.HybridMPC.step` takes it:
        ``{"node_limit": node_budget}``, or ``{"time_limit": time_budget}`` (s) in
        ``realtime`` use."""
        if self.realtime:
            return {"time_limit": self.time_budget}
        return {"node_limit": int(self.node_budget)}

    def task_limits(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """Joint velocity (rad/s) and acceleration (rad/s^2) limits of the nominal task:
        ``v_task_scale`` and ``a_task_scale`` of the robot's."""
        return (np.asarray(robot.v_max, float) * self.v_task_scale,
                np.asarray(robot.a_max, float) * self.a_task_scale)

    def corrective_limits_of(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """Joint velocity (rad/s) and acceleration (rad/s^2) limits of every corrective
        motion (see ``corrective_limits``): the robot's, or the task's."""
        if self.corrective_limits == "task":
            return self.task_limits(robot)
        return np.asarray(robot.v_max, float), np.asarray(robot.a_max, float)

    def with_(self, **changes) -> ControllerConfig:
        """A copy with some fields changed (unknown names raise)."""
        known = {f.name for f in fields(self)}
        bad = set(changes) - known
        if bad:
            raise ModelError(f"unknown controller setting(s) {sorted(bad)}; known: "
                             f"{sorted(known)}")
        return replace(self, **changes)


_BOOLS = ("compiled", "csf_null_space", "stagewise_swept", "braking_terminal",
          "braking_first", "gate_corrective", "realtime", "shield")
_INTS = ("N", "max_pairs", "node_budget", "shield_substeps")
_MAY_BE_INFINITE = ("j_max",)
_TEXT = ("backend", "one_step_objective", "corrective_limits")
_OPTIONAL = ("human_horizon",)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and \
        not isinstance(value, (bool, np.bool_))


def _check_types(cfg) -> None:
    """Every setting is a scalar of its kind: a weight or a bound given as a list, an array
    or a string (a typo in ``--set``) is named, with the kind it needs."""
    for f in fields(cfg):
        name, value = f.name, getattr(cfg, f.name)
        if name == "extra":
            if not isinstance(value, dict):
                raise ModelError("ControllerConfig.extra must be a dict")
            continue
        if name in _BOOLS:
            if not isinstance(value, (bool, np.bool_)):
                raise ModelError(f"ControllerConfig.{name} must be true or false, got "
                                 f"{value!r}")
        elif name in _TEXT:
            if not isinstance(value, str):
                raise ModelError(f"ControllerConfig.{name} must be a string, got {value!r}")
        elif name in _INTS:
            if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
                raise ModelError(f"ControllerConfig.{name} must be a positive integer, got "
                                 f"{value!r}")
        elif value is None and name in _OPTIONAL:
            continue
        elif not _is_number(value):
            shape = f" of shape {np.shape(value)}" if np.ndim(value) else ""
            raise ModelError(f"ControllerConfig.{name} must be one number (the same for every "
                             f"joint), got {type(value).__name__}{shape}: {value!r}")
        elif np.isnan(value):
            raise ModelError(f"ControllerConfig.{name} is NaN; give a number")
        elif np.isinf(value) and name not in _MAY_BE_INFINITE:
            raise ModelError(f"ControllerConfig.{name} is {value}; give a finite number")


@dataclass(frozen=True)
class ISOConfig:
    """ISO/TS 15066 speed and separation monitoring figures.

    S_p = v_h (T_r + T_s) + v_r T_r + B + C + Z_d + Z_r.

    Attributes
    ----------
    v_h : float
        Human approach speed, m/s (ISO: 1.6; 2.0 near the robot for arms).
    T_r : float
        Robot reaction time, s (here one control step plus sensing: 0.1).
    a_stop : float
        Braking deceleration of the robot's points, m/s^2, giving T_s = v_r / a_stop and
        B = v_r^2 / (2 a_stop).
    C : float
        Intrusion distance, m (0: the capsules already enclose the body).
    Z_d, Z_r : float
        Position uncertainties of the sensing and of the robot, m.
    """

    v_h: float = 1.6
    T_r: float = 0.1
    a_stop: float = 2.0
    C: float = 0.0
    Z_d: float = 0.02
    Z_r: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not _is_number(value) or not np.isfinite(value):
                raise ModelError(f"ISOConfig.{f.name} must be a finite number, got {value!r}")
            if f.name == "a_stop" and not value > 0:
                raise ModelError(f"ISOConfig.a_stop is a braking deceleration and must be > 0 "
                                 f"m/s^2, got {value!r}")
            if value < 0:
                raise ModelError(f"ISOConfig.{f.name} must be >= 0, got {value!r}")

    def protective_distance(self, v_r: float) -> float:
        """S_p for robot speed ``v_r`` towards the human, m."""
        v_r = max(float(v_r), 0.0)
        T_s = v_r / self.a_stop
        B = v_r ** 2 / (2.0 * self.a_stop)
        return self.v_h * (self.T_r + T_s) + v_r * self.T_r + B + self.C + self.Z_d + self.Z_r
