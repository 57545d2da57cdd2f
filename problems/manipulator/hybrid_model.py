"""The paper's switched system (eq. 5) declared through the generic hybrid layer.

Three accelerations per stage: the nominal one (a known parameter sequence from the
trajectory generator), the soft dodge (another known sequence) and the hard correction f
(a decision, |f| <= a_max).  Binaries d1 (soft) and d2 (hard), at most one active
(eq. 12).  The product d2 * Ts * f is handed to the layer, which derives z and the big-M
rows of eq. 6 from the bounds of f (and then eliminates f, since it enters nowhere else).

    qd_{k+1} = qd_k + Ts u_nom + d1 Ts (u_dodge - u_nom) - d2 Ts u_nom + z,  z = d2 Ts f
    q_{k+1}  = q_k + Ts/2 (qd_k + qd_{k+1})

Safety (eq. 3): with the frozen rows E = n' J and H = d - d_min at the current q_k,
``E (q_{k+h} - q_k) <= H`` for h = 1..N.  Since q_{k+h} - q_k = Ts/2 (qd_k + 2 sum qd + qd_{k+h})
under eq. 5, this is eq. 3 with the paper's E scaled by 2/Ts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading

import numpy as np

from toolbox.errors import ModelError
from toolbox.hybrid import AtMostOne, Cost, HybridSystem
from toolbox.mpc import HybridMPC

from .config import ControllerConfig

#: weight of the braking terminal row's auxiliaries w (rad/s)^-2 and tau (s^-2)
BRAKE_AUX_WEIGHT = 1e-4

#: the parameters of the braking terminal row (:func:`add_braking_terminal`)
BRAKING_PARAMETERS = ("K_brake", "vh_brake", "H_brake")

#: the modes of eq. 5, by the binaries that select them: neither, d1 (soft), d2 (hard)
MODES = ("nominal", "soft", "hard")


def acceleration(u_nom, u_dodge, d1, d2, f):
    """Eq. 5: the acceleration that the binaries select, rad/s^2,
    ``u_nom + d1 (u_dodge - u_nom) + d2 (f - u_nom)`` (at most one of d1, d2 is 1).

    :func:`manipulator_system` declares the same with ``d2 Ts f`` as the product ``z``.
    """
    return u_nom + d1 * (u_dodge - u_nom) + d2 * (f - u_nom)


def next_position(q, qd, qd_next, Ts: float):
    """Eq. 5's position update, ``q + Ts/2 (qd + qd_next)`` (rad; numbers or CasADi)."""
    return q + 0.5 * Ts * (qd + qd_next)


def stage_mode(variables, stage: int = 0) -> str:
    """The mode of :data:`MODES` that the binaries of a solution select at ``stage``."""
    d1, d2 = float(variables["d1"][stage, 0]), float(variables["d2"][stage, 0])
    return "hard" if d2 > 0.5 else "soft" if d1 > 0.5 else "nominal"


def applied_acceleration(variables, u_nom, u_dodge, stage: int = 0) -> np.ndarray:
    """The acceleration (rad/s^2) that eq. 5 applies at ``stage`` for a solution's
    ``variables`` (``d1``, ``d2``, ``f``) and the parameter sequences ``u_nom``,
    ``u_dodge`` (N, n)."""
    d1 = np.rint(variables["d1"][stage, 0])
    d2 = np.rint(variables["d2"][stage, 0])
    return acceleration(u_nom[stage], u_dodge[stage], d1, d2, variables["f"][stage])


def nominal_is_safe(q, qd, u_nom, E, H, Ts: float) -> bool:
    """Whether the nominal sequence ``u_nom`` (N, n) keeps every safety row
    ``E (q_{k+h} - q_k) <= H`` (``H``: (m,) or per stage (N, m)) under eq. 5."""
    dq, v = np.zeros_like(q), np.asarray(qd, float)
    H = np.broadcast_to(H, (len(u_nom), len(E)))
    for h, u in enumerate(u_nom):
        v_next = v + Ts * u
        dq = next_position(dq, v, v_next, Ts)
        v = v_next
        if np.any(E @ dq > H[h] + 1e-12):
            return False
    return True


def manipulator_system(q_lower: np.ndarray, q_upper: np.ndarray, v_max: np.ndarray,
                       a_max: np.ndarray, cfg: ControllerConfig,
                       recovery: bool = False, a_brake: np.ndarray | None = None
                       ) -> HybridSystem:
    """The hybrid system for ``n`` actuated joints with limits (rad, rad/s, rad/s^2).

    With ``recovery`` the safety rows get one slack per stage (``slack >= 0``, m), for the
    recovery problem solved when the clearance is already below the margin and the hard
    rows admit no solution; the recovery problem has no braking terminal row.  With
    ``cfg.braking_terminal`` (and not ``recovery``) the braking terminal row of
    :func:`add_braking_terminal` is added, for braking decelerations ``a_brake``
    (rad/s^2; default ``a_max``).  With ``cfg.braking_first`` the first-step braking row
    of :func:`add_braking_first` is added, to the recovery problem too (unslacked).
    """
    n = len(a_max)
    Ts = cfg.Ts
    s = HybridSystem("manipulator")
    q = s.state("q", n, lb=q_lower, ub=q_upper)
    qd = s.state("qd", n, lb=-np.asarray(v_max), ub=v_max)
    f = s.input("f", n, lb=-np.asarray(a_max), ub=a_max)
    d1 = s.binary("d1")
    d2 = s.binary("d2")
    u_nom = s.parameter("u_nom", n)
    u_dodge = s.parameter("u_dodge", n)
    s.parameter("q_f", n)
    q_now = s.parameter("q_now", n)
    E = s.parameter("E", (cfg.max_pairs, n))
    H = s.parameter("H", cfg.max_pairs)
    z = s.product(d2, Ts * f, name="z")
    # eq. 5, Ts * acceleration(u_nom, u_dodge, d1, d2, f) with d2 Ts f as z
    qd_next = qd + Ts * u_nom + d1 * Ts * (u_dodge - u_nom) - d2 * Ts * u_nom + z
    s.set_dynamics(qd, qd_next)
    q_next = next_position(q, qd, qd_next, Ts)
    s.set_dynamics(q, q_next)
    s.add_logic(AtMostOne(d1, d2), name="one_mode")
    if cfg.gate_corrective:
        # "f ... enforce[s] the constraints (3) in those cases when other modes cannot":
        # allow = 0 when the nominal sequence keeps every safety row (set each step)
        allow = s.parameter("allow", 1)
        s.constraint(d1 + d2 - allow, ub=0.0, name="corrective_gate")
    if recovery:
        slack = s.auxiliary("slack", 1, lb=0.0, ub=np.inf)
        s.constraint(E @ (q_next - q_now) - slack, ub=H, name="safety")
    else:
        s.constraint(E @ (q_next - q_now), ub=H, name="safety")
        if cfg.braking_terminal:
            add_braking_terminal(s, q, qd, q_now, E, v_max,
                                 a_max if a_brake is None else a_brake, cfg.max_pairs)
    if cfg.braking_first:
        add_braking_first(s, q_next, qd_next, q_now, v_max,
                          a_max if a_brake is None else a_brake, cfg.max_pairs)
    return s


def add_braking_first(s: HybridSystem, q_next, qd_next, q_now, v_max, a_brake,
                      max_pairs: int) -> None:
    """The first-step braking row (docs/safety.md, "The first-step braking row").

    The state the first command leads to, ``(q_1, qd_1)``, must be able to brake to rest
    (every joint at ``a_brake``) clear of the person's occupancy: the shield's own
    condition, to first order.  A stage auxiliary ``tau`` (s) with
    ``a_brake_i tau >= on |qd_next,i|`` (two rows per joint) and, per safety pair r::

        E1_r (q_next - q_now) + G_r qd_next + vh_r tau <= H1_r

    with the per-stage parameters ``on`` (1 at stage 0, 0 after), ``E1`` (max_pairs, n;
    m/rad: the rows against the occupancy one interval ahead), ``G`` (max_pairs, n;
    m s/rad: the pair's capsule lever arms over ``2 a_brake`` times the slope of the
    chord of ``qd^2`` over the speeds the first step can reach), ``vh`` (max_pairs; m/s:
    the body part's speed cap, plus the lever arms of the joints whose reachable speeds
    straddle zero) and ``H1`` (max_pairs; m), all zero (``H1`` padded) after stage 0,
    set every step by the controller
    (:func:`problems.manipulator.safety.braking_first_rows`).  After
    stage 0 the rows are empty and ``tau`` sits at 0 (its tiny weight).
    """
    v_max, a_brake = np.asarray(v_max, float), np.asarray(a_brake, float)
    if np.any(a_brake <= 0):
        raise ModelError(f"braking decelerations must be > 0 rad/s^2, got {a_brake}")
    n = len(v_max)
    on = s.parameter("on_brake1", 1)
    E = s.parameter("E_brake1", (max_pairs, n))
    G = s.parameter("G_brake1", (max_pairs, n))
    vh = s.parameter("vh_brake1", max_pairs)
    H1 = s.parameter("H_brake1", max_pairs)
    tau = s.auxiliary("tau_brake1", 1, lb=0.0, ub=float(np.max(v_max / a_brake)))
    s.constraint(a_brake * tau - on * qd_next, lb=0.0, name="brake1_time_pos")
    s.constraint(a_brake * tau + on * qd_next, lb=0.0, name="brake1_time_neg")
    s.constraint(E @ (q_next - q_now) + G @ qd_next + vh * tau, ub=H1, name="brake_first")


def add_braking_terminal(s: HybridSystem, q, qd, q_now, E, v_max, a_brake,
                         max_pairs: int) -> None:
    """The braking terminal row (docs/safety.md, "The guarantee inside the MPC").

    Terminal auxiliaries ``w`` (n, rad/s) and ``tau`` (s) with ``w >= |qd_N|`` (two rows
    per joint) and ``tau >= w_i / a_brake_i`` (one row per joint), and per safety pair r::

        E_r (q_N - q_now) + K_r w + vh_r tau <= H_T,r

    with the parameters ``K`` (max_pairs, n; m s/rad: the pair's robot capsule's lever
    arms times ``v_max / (2 a_brake)``), ``vh`` (max_pairs; m/s: the pair's body part's
    speed bound) and ``H_T`` (max_pairs; m) set every step by the controller
    (:func:`problems.manipulator.safety.braking_terminal_rows`).
    """
    v_max, a_brake = np.asarray(v_max, float), np.asarray(a_brake, float)
    if np.any(a_brake <= 0):
        raise ModelError(f"braking decelerations must be > 0 rad/s^2, got {a_brake}")
    n = len(v_max)
    K = s.parameter("K_brake", (max_pairs, n))
    vh = s.parameter("vh_brake", max_pairs)
    H_T = s.parameter("H_brake", max_pairs)
    w = s.auxiliary("w_brake", n, lb=0.0, ub=v_max, terminal=True)
    tau = s.auxiliary("tau_brake", 1, lb=0.0, ub=float(np.max(v_max / a_brake)),
                      terminal=True)
    s.constraint(w - qd, lb=0.0, name="brake_speed_pos", terminal=True)
    s.constraint(w + qd, lb=0.0, name="brake_speed_neg", terminal=True)
    s.constraint(a_brake * tau - w, lb=0.0, name="brake_time", terminal=True)
    s.constraint(E @ (q - q_now) + K @ w + vh * tau, ub=H_T, name="brake_terminal",
                 terminal=True)


def manipulator_cost(s: HybridSystem, cfg: ControllerConfig) -> Cost:
    """Eq. 13 with the switching penalty: W_q on q - q_f, W_delta on (d1, d2), W_f on f."""
    v = s.variables
    q, q_f = v["q"].sym, v["q_f"].sym
    cost = Cost().track(q, cfg.w_q, ref=q_f, terminal_weight=cfg.w_q)
    cost.track(v["d1"].sym, cfg.w_soft).track(v["d2"].sym, cfg.w_hard)
    cost.track(v["f"].sym, cfg.w_f)
    if cfg.w_qd > 0 or cfg.w_qd_terminal > 0:
        cost.track(v["qd"].sym, cfg.w_qd, terminal_weight=cfg.w_qd_terminal)
    if cfg.w_switch > 0:
        cost.switch_penalty(v["d1"].sym, cfg.w_switch).switch_penalty(v["d2"].sym, cfg.w_switch)
    if "w_brake" in v:
        # w and tau enter no other term: a tiny weight makes the QP strictly convex (DAQP
        # needs it) and keeps them at their lower bounds max|qd_N|, max w / a
        cost.terminal_track(v["w_brake"].sym, BRAKE_AUX_WEIGHT)
        cost.terminal_track(v["tau_brake"].sym, BRAKE_AUX_WEIGHT)
    if "tau_brake1" in v:
        cost.track(v["tau_brake1"].sym, BRAKE_AUX_WEIGHT)
    if "slack" in v:
        # exact-penalty style: a linear price dominates every other term per metre of
        # missing clearance, the quadratic part spreads the recovery over the horizon
        cost.linear(v["slack"].sym, cfg.w_slack).track(v["slack"].sym, 10 * cfg.w_slack)
    return cost


def manipulator_mpc(q_lower, q_upper, v_max, a_max, cfg: ControllerConfig,
                    recovery: bool = False, a_brake=None, **mpc_options) -> HybridMPC:
    """The parametric hybrid MPC, built once (``recovery``: with slacked safety rows;
    ``a_brake``: braking decelerations of the braking terminal row, rad/s^2).

    Inside :func:`shared_models` a model of the same arguments built before in this
    process is handed out again as :meth:`~toolbox.mpc.HybridMPC.fresh` copy."""
    key = _model_key(q_lower, q_upper, v_max, a_max, cfg, recovery, a_brake, mpc_options) \
        if getattr(_SHARING, "depth", 0) else None
    if key is not None and key in _MODELS:
        return _MODELS[key].fresh()
    s = manipulator_system(q_lower, q_upper, v_max, a_max, cfg, recovery, a_brake)
    mpc = HybridMPC(s, manipulator_cost(s, cfg), cfg.N, backend=cfg.backend, **mpc_options)
    if key is not None:
        if len(_MODELS) >= _MAX_MODELS:
            _MODELS.clear()
        _MODELS[key] = mpc
        return mpc.fresh()
    return mpc


#: Models built inside :func:`shared_models`, by their arguments (this process only).
_MODELS: dict[tuple, HybridMPC] = {}
_MAX_MODELS = 16
_SHARING = threading.local()              # depth of shared_models() blocks, per thread


@contextlib.contextmanager
def shared_models():
    """Within the block, :func:`manipulator_mpc` builds each model once per process and
    set of arguments and hands out fresh copies of it (``HybridMPC.fresh``: the same
    answers as a new build, tests/test_sweep.py): a sweep's worker builds the hybrid's
    two MIQPs once instead of once per run.  The copies share evaluation buffers, so
    only callers that step one controller at a time may use it (the sweep's tasks hold
    :data:`~problems.manipulator.study.output.RUN_LOCK`)."""
    _SHARING.depth = getattr(_SHARING, "depth", 0) + 1
    try:
        yield
    finally:
        _SHARING.depth -= 1


def _model_key(q_lower, q_upper, v_max, a_max, cfg, recovery, a_brake, mpc_options):
    def arr(a):
        return None if a is None else tuple(np.asarray(a, float).reshape(-1).tolist())

    settings = tuple((f.name, getattr(cfg, f.name)) for f in dataclasses.fields(cfg)
                     if f.compare)
    return (arr(q_lower), arr(q_upper), arr(v_max), arr(a_max), settings, bool(recovery),
            arr(a_brake), repr(sorted(mpc_options.items())))
