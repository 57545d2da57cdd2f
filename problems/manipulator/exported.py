"""The manipulator's hybrid controller exported as C, and the controller that runs on it.

:func:`export_manipulator` writes one folder with five exports, each with its own
Makefile, libraries, check program and test vectors recorded from a closed loop:

* ``miqp/``: the MIQP step (``manipulator_step``), the controller's problem exactly
  (product-factor elimination on: the hard acceleration f comes back as z / (Ts));
* ``recovery/``: the recovery MIQP with slacked safety rows (``manipulator_recovery_step``),
  solved when the hard rows admit no solution;
* ``rows/``: the safety rows E, H (``manipulator_rows``) from the joint positions and
  the human's swept capsules, generated from the CasADi kinematics and capsule distances;
* ``dodge/``: the dodge configuration q_ev of eq. 4 (``manipulator_dodge``), from the
  same kinematics and distances (:mod:`problems.manipulator.symbolic`);
* ``fallback/``: the safe fallback (``manipulator_evasive``, the one-step evasive QP
  solved by DAQP, and ``manipulator_brake``, the maximal braking stop);

and a top-level Makefile (``make``, ``make check`` in all five).  The C side then has
everything of a control step except the trajectory generator (Ruckig: the nominal and
dodge acceleration sequences) and the sensing (human capsules, swept volumes).
:class:`CHybridController` is the hybrid controller with the MIQP steps, the safety
rows, q_ev and the fallbacks swapped for the loaded C libraries; its Ruckig sequences and
swept volumes are the Python ones.  See docs/export.md.

    python -m problems.manipulator.exported --out DIR [--t-max 90]

exports (if needed) and runs the paper scenario with the Python and the C controller.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox import export as cexport
from toolbox.errors import ModelError
from toolbox.export.clearance import (
    ClearanceSpec,
    generate_clearance,
    load_clearance,
    obstacle_array,
)
from toolbox.export.library import CFunction, generate_library, load_library
from toolbox.geometry import CapsuleDistance
from toolbox.problem_file import Option

from .config import ControllerConfig
from .controllers import HybridController, one_step_avoidance
from .safety import PAD_H, SafetyRows, safety_rows
from .safety_field import dodge_configuration
from .symbolic import braking_function, dodge_function, evasive_qp_function
from .trajectory import braking

NAME = "manipulator"
FOLDERS = {"step": "miqp", "recovery": "recovery", "rows": "rows", "dodge": "dodge",
           "fallback": "fallback"}
TOP_MAKEFILE = """# The manipulator's exported controller: MIQP step, recovery step, safety rows,
# dodge configuration, fallbacks (evasive QP, braking).
SUBDIRS = miqp recovery rows dodge fallback

all:
\tfor d in $(SUBDIRS); do $(MAKE) -C $$d all || exit 1; done

check:
\tfor d in $(SUBDIRS); do $(MAKE) -C $$d check || exit 1; done

clean:
\tfor d in $(SUBDIRS); do $(MAKE) -C $$d clean; done

.PHONY: all check clean
"""


@dataclass
class Recording:
    """Inputs of each control step of a closed loop.

    ``step`` and ``recovery``: ``(x0, params, previous)`` of every MIQP and recovery
    MIQP call, the arguments of ``HybridMPC.solve``; ``rows``: ``(q, S0, S1, SR)`` of
    every safety-row evaluation (rad, m); ``dodge``: ``(q, qd, q_f, S0, S1, SR)`` of every
    q_ev evaluation (rad, rad/s, m).
    """

    step: list = field(default_factory=list)
    recovery: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    dodge: list = field(default_factory=list)


class _Recorded:
    """A HybridMPC (or ExportedMPC) whose step inputs are appended to a list."""

    def __init__(self, mpc, sink: list) -> None:
        self._mpc, self._sink = mpc, sink

    def step(self, x0, params, **kw):
        prev = self._mpc.memory[0]
        self._sink.append((np.array(x0, float), {k: np.array(v, float)
                                                 for k, v in params.items()},
                           None if prev is None else np.array(prev, float)))
        return self._mpc.step(x0, params, **kw)

    @property
    def memory(self):
        return self._mpc.memory

    @memory.setter
    def memory(self, value) -> None:
        self._mpc.memory = value

    def __getattr__(self, name):
        return getattr(self._mpc, name)


class CHybridController(HybridController):
    """The hybrid controller with its MIQP steps, safety rows, q_ev and fallbacks in C.

    Parameters
    ----------
    robot, cfg : as :class:`HybridController`.
    export_dir : path, optional
        A built :func:`export_manipulator` folder; None keeps the Python parts (useful
        with ``record``).
    record : Recording, optional
        Collects the inputs of every MIQP, recovery MIQP, safety-row and q_ev evaluation.
    """

    name = "hybrid_c"

    def __init__(self, robot, cfg: ControllerConfig | None = None, export_dir=None,
                 record: Recording | None = None, **options) -> None:
        super().__init__(robot, cfg, **options)
        self.record = record
        self.rows_lib = self.dodge_lib = self.fallback_lib = None
        if export_dir is not None:
            out = Path(export_dir)
            for key in ("dodge", "fallback"):
                if not (out / FOLDERS[key] / "meta.json").is_file():
                    raise cexport.ExportError(f"{out} has no {FOLDERS[key]}/ (an export of "
                                             "an older version); export again")
            self.mpc = cexport.ExportedMPC(self.mpc, out / FOLDERS["step"])
            self.recovery = cexport.ExportedMPC(self.recovery, out / FOLDERS["recovery"])
            self.rows_lib = load_clearance(out / FOLDERS["rows"])
            self.dodge_lib = load_library(out / FOLDERS["dodge"])
            self.fallback_lib = load_library(out / FOLDERS["fallback"])
            dodge_nh = self.dodge_lib.meta["functions"][0]["in_shapes"][3][1]
            if self.rows_lib.max_rows != self.cfg.max_pairs or \
                    self.rows_lib.nc != len(robot.capsules) or dodge_nh != self.rows_lib.nh:
                raise cexport.ExportError(f"{out} was exported for another robot or "
                                         "max_pairs; export again")
        if record is not None:
            self.mpc = _Recorded(self.mpc, record.step)
            self.recovery = _Recorded(self.recovery, record.recovery)

    def safety_rows(self, q, geo, swept) -> SafetyRows:
        if self.record is not None:
            self.record.rows.append((np.array(q, float), swept.p0.copy(), swept.p1.copy(),
                                     np.array(swept.radius, float)))
        if self.rows_lib is None:
            return super().safety_rows(q, geo, swept)
        E, H, pairs = self.rows_lib.rows(q, swept.p0, swept.p1, swept.radius)
        pd = self.rows_lib.pair_data()
        s, t, normal = pd["s"], pd["t"], pd["normal"]
        axis_a = geo.P0[:, None] + s[..., None] * (geo.P1 - geo.P0)[:, None]
        axis_b = swept.p0[None] + t[..., None] * (swept.p1 - swept.p0)[None]
        RA, RB = geo.radii[:, None, None], np.asarray(swept.radius)[None, :, None]
        dist = CapsuleDistance(pd["distance"], axis_a + RA * normal, axis_b - RB * normal,
                               normal, axis_a, axis_b, s, t)
        return SafetyRows(E, H, pairs, dist, pd["jacobian"])

    def dodge(self, q, qd, target, geo, rows, swept) -> np.ndarray:
        if self.record is not None:
            self.record.dodge.append((np.array(q, float), np.array(qd, float),
                                      np.array(target, float), swept.p0.copy(),
                                      swept.p1.copy(), np.array(swept.radius, float)))
        if self.dodge_lib is None:
            return super().dodge(q, qd, target, geo, rows, swept)
        obst = obstacle_array(swept.p0, swept.p1, swept.radius).T
        return self.dodge_lib.manipulator_dodge(q, qd, target, obst)

    def evasive(self, q, qd, target, rows) -> tuple[np.ndarray, bool]:
        if self.fallback_lib is None:
            return super().evasive(q, qd, target, rows)
        u, flag = self.fallback_lib.manipulator_evasive(q, qd, target, rows.E, rows.H)
        return u, flag == 1

    def brake(self, qd) -> np.ndarray:
        if self.fallback_lib is None:
            return super().brake(qd)
        return self.fallback_lib.manipulator_brake(qd)


def record_run(robot, scenario, cfg: ControllerConfig | None = None,
               t_max: float = 12.0) -> tuple[Recording, dict]:
    """Inputs of every step of a Python closed loop (``t_max`` s of ``scenario``)."""
    from .run import run

    rec = Recording()
    metrics, _ = run(robot, scenario, CHybridController, cfg, t_max=t_max,
                     controller_options={"record": rec})
    return rec, metrics


def clearance_spec(robot, cfg: ControllerConfig, n_obstacles: int) -> ClearanceSpec:
    """The controller's safety rows against ``n_obstacles`` swept capsules."""
    return ClearanceSpec(robot.casadi_capsule_endpoints(),
                         np.array([c.radius for c in robot.capsules]), n_obstacles,
                         cfg.max_pairs, cfg.pair_cutoff, cfg.d_min, PAD_H)


def reference_parts(robot, cfg: ControllerConfig, q, qd, q_f, S0, S1, SR) -> dict:
    """The Python controller's rows, q_ev, evasive acceleration and braking at one state:
    ``{"E", "H", "q_ev", "evasive": (u, solved), "brake"}`` (rad, rad/s^2, m)."""
    geo = robot.snapshot(q)
    rows = safety_rows(geo, S0, S1, SR, cfg)
    q_ev = dodge_configuration(q, qd, geo.ee_position, robot.snapshot(q_f).ee_position,
                               geo.ee_jacobian, geo, rows, robot.q_lower, robot.q_upper, cfg)
    return {"E": rows.E, "H": rows.H, "q_ev": q_ev,
            "evasive": one_step_avoidance(robot, cfg, q, qd, q_f, rows),
            "brake": braking(qd, robot.a_max, cfg.Ts)}


def _part_cases(robot, cfg: ControllerConfig, recording: Recording) -> dict:
    """Test vectors of ``manipulator_dodge``, ``manipulator_evasive`` and
    ``manipulator_brake`` from the recorded q_ev evaluations (and three braking edge
    cases: at rest, at the velocity limits, within one step of rest)."""
    cases: dict[str, list] = {"manipulator_dodge": [], "manipulator_evasive": [],
                              "manipulator_brake": []}
    for q, qd, q_f, S0, S1, SR in recording.dodge:
        ref = reference_parts(robot, cfg, q, qd, q_f, S0, S1, SR)
        cases["manipulator_dodge"].append(((q, qd, q_f, obstacle_array(S0, S1, SR).T),
                                           (ref["q_ev"],)))
        cases["manipulator_evasive"].append(((q, qd, q_f, ref["E"], ref["H"]),
                                             ref["evasive"]))
        cases["manipulator_brake"].append(((qd,), (ref["brake"],)))
    for qd in (np.zeros(robot.n), np.asarray(robot.v_max), -0.5 * cfg.Ts * robot.a_max):
        cases["manipulator_brake"].append(((qd,), (braking(qd, robot.a_max, cfg.Ts),)))
    return cases


def export_manipulator(out_dir, robot=None, cfg: ControllerConfig | None = None, *,
                       scenario=None, recording: Recording | None = None,
                       t_max: float = 12.0, daqp_source=None, build: bool = True,
                       check: bool = True, force: bool = False) -> dict:
    """Export the MIQP step, the recovery step, the safety rows, q_ev and the fallbacks
    into ``out_dir``.

    Parameters
    ----------
    out_dir : path
    robot : robots.Robot, optional
        Default YuMi-left (4 base joints).
    cfg : ControllerConfig, optional
        Paper defaults; ``stagewise_swept`` is not exported (per-stage H).
    scenario : optional
        Scenario of the recorded closed loop that gives the test vectors (default
        ``paper``).
    recording : Recording, optional
        Use these recorded inputs instead of running a closed loop.
    t_max : float
        Length of the recorded closed loop, s.
    daqp_source : path, optional
        DAQP 0.11 sources (default: the cached sdist).
    build, check : bool
        Run ``make`` (and ``make check``) in each folder.
    force : bool
        Regenerate even where the hash matches.

    Returns
    -------
    dict
        ``{"step", "recovery", "rows", "dodge", "fallback"}`` ->
        :class:`toolbox.export.Generated`, and ``"log"`` with the build output when built.
    """
    from robots import load_robot
    from robots.human import load_scenario

    robot = robot or load_robot("yumi_left")
    cfg = cfg or ControllerConfig()
    if cfg.stagewise_swept:
        raise cexport.ExportError("stagewise_swept=True is not exported (per-stage H); "
                                 "export with the paper's single swept volume")
    out = Path(out_dir)
    if recording is None:
        recording, _ = record_run(robot, scenario or load_scenario("paper"), cfg, t_max)
    if not recording.step or not recording.rows or not recording.dodge:
        raise cexport.ExportError("the recording has no steps (or no q_ev evaluations: "
                                 "an older recording); record a closed loop again")
    ctrl = HybridController(robot, cfg)
    gens = {
        "step": cexport.generate(ctrl.mpc, out / FOLDERS["step"], NAME,
                                daqp_source_path=daqp_source, params=recording.step[0][1],
                                test_cases=recording.step, force=force),
        "recovery": cexport.generate(ctrl.recovery, out / FOLDERS["recovery"],
                                    f"{NAME}_recovery", daqp_source_path=daqp_source,
                                    params=recording.step[0][1],
                                    test_cases=recording.recovery or recording.step[:20],
                                    force=force),
    }

    def reference(q, S0, S1, SR):
        rows = safety_rows(robot.snapshot(q), S0, S1, SR, cfg)
        return rows.E, rows.H, rows.pairs

    spec = clearance_spec(robot, cfg, len(recording.rows[0][1]))
    gens["rows"] = generate_clearance(spec, out / FOLDERS["rows"], f"{NAME}_rows",
                                      test_cases=recording.rows,
                                      reference=reference, force=force)
    cases = _part_cases(robot, cfg, recording)
    dodge = CFunction(dodge_function(robot, cfg, spec, f"{NAME}_dodge"),
                      "The dodge configuration q_ev of eq. 4 (rad): the task step towards "
                      "the end effector of q_f (clipped\nto task_step) plus the kinetostatic "
                      "safety field of the swept capsules; q (rad), qd (rad/s),\nq_f (rad), "
                      "obstacles as manipulator_rows takes them (m).")
    gens["dodge"] = generate_library([dodge], out / FOLDERS["dodge"], f"{NAME}_dodge",
                                     test_cases=cases, force=force)
    fallback = [
        CFunction(evasive_qp_function(robot, cfg, name=f"{NAME}_evasive"),
                  "The one-step evasive acceleration u (rad/s^2), safety rows softened "
                  "(the last resort before\nbraking): q (rad), qd (rad/s), q_f (rad), E "
                  "and H as manipulator_rows returns them.", qp_outputs=robot.n),
        CFunction(braking_function(robot, cfg, f"{NAME}_brake"),
                  "Maximal braking u = -sign(qd) min(a_max, |qd| / Ts) (rad/s^2) from qd "
                  "(rad/s)."),
    ]
    gens["fallback"] = generate_library(fallback, out / FOLDERS["fallback"],
                                        f"{NAME}_fallback", test_cases=cases,
                                        daqp_source_path=daqp_source, force=force)
    (out / "Makefile").write_text(TOP_MAKEFILE)
    (out / "README.txt").write_text(
        "The manipulator's exported controller (see docs/export.md):\n"
        "  miqp/manipulator.h                MIQP step\n"
        "  recovery/manipulator_recovery.h   recovery MIQP step (slacked safety rows)\n"
        "  rows/manipulator_rows.h           safety rows E, H\n"
        "  dodge/manipulator_dodge.h         dodge configuration q_ev (eq. 4)\n"
        "  fallback/manipulator_fallback.h   evasive QP and braking stop\n"
        "make builds all five, make check compares them with the Python controller on\n"
        f"the recorded steps ({len(recording.step)} steps, {len(recording.recovery)} "
        f"recovery steps, {len(recording.rows)} row and q_ev evaluations).\n")
    if build:
        gens["log"] = "".join(cexport.build(out / sub, check=check)
                              for sub in FOLDERS.values())
    return gens


#: options of ``hmpc export manipulator`` (this module is the problem file it loads)
OPTIONS = {
    "robot": Option("yumi_left", str, "robot: yumi_left, panda, ur5 or a URDF path"),
    "scenario": Option("paper", str, "scenario of the recorded closed loop (test vectors)"),
    "record_s": Option(12.0, float, "length of the recorded closed loop, s"),
}


def build(**_options):
    """Not a single MPC problem: the manipulator runs with ``hmpc run manipulator``."""
    raise ModelError("the manipulator is not a plain problem file; use `hmpc run "
                     "manipulator` to simulate it and `hmpc export manipulator --out DIR` "
                     "to export it")


def export(out, *, name: str | None = None, daqp_source=None, build: bool = True,
           robot: str = "yumi_left", scenario: str = "paper",
           record_s: float = 12.0) -> str:
    """``hmpc export manipulator --out DIR``: :func:`export_manipulator`; a summary."""
    from robots import load_robot
    from robots.human import load_scenario

    if name not in (None, NAME):
        raise ModelError(f"the manipulator export's C prefix is {NAME!r} (its parts are "
                         f"{NAME}_step, {NAME}_recovery_step, {NAME}_rows, {NAME}_dodge, "
                         f"{NAME}_evasive, {NAME}_brake); drop --name")
    gens = export_manipulator(out, load_robot(robot), scenario=load_scenario(scenario),
                              t_max=record_s, daqp_source=daqp_source, build=build)
    lines = [f"{'wrote' if g.regenerated else 'unchanged (same hash)'}: {g.out_dir} "
             f"({len(g.files)} files)" for key, g in gens.items() if key != "log"]
    lines += [ln for ln in gens.get("log", "").splitlines() if ln.startswith("matched")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Export (if needed) and run the paper scenario with the Python and the C controller."""
    from robots import load_robot
    from robots.human import load_scenario

    from .run import run

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--out", required=True, help="export folder")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--t-max", type=float, default=90.0)
    args = ap.parse_args(argv)
    robot, scenario = load_robot("yumi_left"), load_scenario(args.scenario)
    export_manipulator(args.out, robot)
    result = {}
    for label, name, opts in (("python", "hybrid", {}),
                              ("c", CHybridController, {"export_dir": args.out})):
        m, _ = run(robot, scenario, name, t_max=args.t_max, controller_options=opts)
        result[label] = {k: m[k] for k in ("completed", "task_time_s", "steps", "contacts",
                                           "fallbacks", "mode_fraction", "solve_time_ms")}
    json.dump(result, sys.stdout, indent=1)
    print()
    same = result["python"]["task_time_s"] == result["c"]["task_time_s"]
    print(f"same task time: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
