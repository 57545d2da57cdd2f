"""Exporting the manipulator's hybrid controller to C: record, generate, build, check.

:func:`export_manipulator` writes one folder with five exports, each with its own
Makefile, libraries, check program and test vectors recorded from a closed loop, in the
sub-folders of :data:`problems.manipulator.exported.FOLDERS` (the MIQP step, the recovery
step, the safety rows, the dodge configuration q_ev and the fallbacks; the module
:mod:`problems.manipulator.exported` describes each and holds
:class:`~problems.manipulator.exported.CHybridController`, the controller that runs on
them), and a top-level Makefile (``make``, ``make check`` in all five).  The test vectors
are the inputs of every step of a closed loop (:func:`record_run`, through
:class:`RecordingController`) and the Python controller's answers to them
(:func:`reference_parts`).  This module is also the problem file of
``hmpc export manipulator``.  See docs/export.md.

    python -m problems.manipulator.study.export --out DIR [--t-max 90]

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
from toolbox.export.clearance import ClearanceSpec, generate_clearance, obstacle_array
from toolbox.export.library import CFunction, generate_library
from toolbox.problem_file import Option

from ..avoidance import evasive_qp_function, one_step_avoidance
from ..config import ControllerConfig
from ..controllers import HybridController
from ..exported import FOLDERS, NAME, CHybridController
from ..safety import PAD_H, safety_rows
from ..safety_field import dodge_configuration
from ..symbolic import braking_function, dodge_function
from ..trajectory import braking
from .options import robot_help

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


class RecordingController(CHybridController):
    """The hybrid controller (its Python parts, or the C ones with ``export_dir``) that
    records the inputs of every MIQP, recovery MIQP, safety-row and q_ev evaluation.

    Parameters
    ----------
    robot, cfg : as :class:`~problems.manipulator.controllers.HybridController`.
    record : Recording, optional
        Where the inputs go (a new one if omitted; the attribute ``record``).
    export_dir : path, optional
        As :class:`~problems.manipulator.exported.CHybridController`.
    """

    def __init__(self, robot, cfg: ControllerConfig | None = None,
                 record: Recording | None = None, export_dir=None, **options) -> None:
        super().__init__(robot, cfg, export_dir, **options)
        self.record = record if record is not None else Recording()
        self.mpc = _Recorded(self.mpc, self.record.step)
        self.recovery = _Recorded(self.recovery, self.record.recovery)

    def safety_rows(self, q, geo, swept):
        self.record.rows.append((np.array(q, float), swept.p0.copy(), swept.p1.copy(),
                                 np.array(swept.radius, float)))
        return super().safety_rows(q, geo, swept)

    def dodge(self, q, qd, target, geo, rows, swept) -> np.ndarray:
        self.record.dodge.append((np.array(q, float), np.array(qd, float),
                                  np.array(target, float), swept.p0.copy(),
                                  swept.p1.copy(), np.array(swept.radius, float)))
        return super().dodge(q, qd, target, geo, rows, swept)


def record_run(robot, scenario, cfg: ControllerConfig | None = None,
               t_max: float = 12.0) -> tuple[Recording, dict]:
    """Inputs of every step of a Python closed loop (``t_max`` s of ``scenario``)."""
    from .run import run

    rec = Recording()
    metrics, _ = run(robot, scenario, RecordingController, cfg, t_max=t_max,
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
                       check: bool = True, force: bool = False,
                       tree: str = cexport.DEFAULT_TREE) -> dict:
    """Export the MIQP step, the recovery step, the safety rows, q_ev and the fallbacks
    into ``out_dir``.

    Parameters
    ----------
    out_dir : path
    robot : robots.Robot, optional
        Default YuMi-left (4 base joints).
    cfg : ControllerConfig, optional
        Paper defaults; ``stagewise_swept``, ``braking_terminal`` and ``braking_first`` are
        not exported (per-stage H): an :class:`~toolbox.export.ExportError` says so.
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
    tree : {"hmpc", "daqp"}
        The branch and bound of the MIQP and recovery steps
        (:func:`toolbox.export.generate`).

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
    if cfg.stagewise_swept or cfg.braking_terminal or cfg.braking_first:
        option = "stagewise_swept" if cfg.stagewise_swept else \
            "braking_terminal" if cfg.braking_terminal else "braking_first"
        implied = "" if cfg.stagewise_swept else f" ({option} implies stagewise_swept)"
        raise cexport.ExportError(
            f"{option}=True is not exported: the exported safety rows have one H for all "
            f"stages (the paper's single swept volume), and {option} needs one per stage"
            f"{implied}; export with {option}=false, or export the MIQP step alone with "
            f"toolbox.export.generate(HybridController(robot, cfg).mpc, ...)")
    out = Path(out_dir)
    if recording is None:
        recording, _ = record_run(robot, scenario or load_scenario("paper"), cfg, t_max)
    if not recording.step or not recording.rows or not recording.dodge:
        raise cexport.ExportError("the recording has no steps (or no q_ev evaluations: "
                                 "an older recording); record a closed loop again")
    gens = _export_miqps(HybridController(robot, cfg), out, recording, daqp_source, force,
                         tree)
    spec = clearance_spec(robot, cfg, len(recording.rows[0][1]))
    gens["rows"] = _export_rows(robot, cfg, spec, out, recording, force)
    gens.update(_export_parts(robot, cfg, spec, out, recording, daqp_source, force))
    _write_top_level(out, recording)
    if build:
        gens["log"] = "".join(cexport.build(out / sub, check=check)
                              for sub in FOLDERS.values())
    return gens


def _export_miqps(ctrl: HybridController, out: Path, recording: Recording, daqp_source,
                  force: bool, tree: str = cexport.DEFAULT_TREE) -> dict:
    """The MIQP step and the recovery step, checked on the recorded MIQP inputs."""
    params = recording.step[0][1]
    return {
        "step": cexport.generate(ctrl.mpc, out / FOLDERS["step"], NAME,
                                daqp_source_path=daqp_source, params=params,
                                test_cases=recording.step, force=force, tree=tree),
        "recovery": cexport.generate(ctrl.recovery, out / FOLDERS["recovery"],
                                    f"{NAME}_recovery", daqp_source_path=daqp_source,
                                    params=params,
                                    test_cases=recording.recovery or recording.step[:20],
                                    force=force, tree=tree),
    }


def _export_rows(robot, cfg: ControllerConfig, spec: ClearanceSpec, out: Path,
                 recording: Recording, force: bool):
    """The safety rows, checked against :func:`~problems.manipulator.safety.safety_rows`."""
    def reference(q, S0, S1, SR):
        rows = safety_rows(robot.snapshot(q), S0, S1, SR, cfg)
        return rows.E, rows.H, rows.pairs

    return generate_clearance(spec, out / FOLDERS["rows"], f"{NAME}_rows",
                              test_cases=recording.rows, reference=reference, force=force)


def _export_parts(robot, cfg: ControllerConfig, spec: ClearanceSpec, out: Path,
                  recording: Recording, daqp_source, force: bool) -> dict:
    """q_ev and the fallbacks (evasive QP, braking), checked on the recorded q_ev
    evaluations (:func:`_part_cases`)."""
    cases = _part_cases(robot, cfg, recording)
    dodge = CFunction(dodge_function(robot, cfg, spec, f"{NAME}_dodge"),
                      "The dodge configuration q_ev of eq. 4 (rad): the task step towards "
                      "the end effector of q_f (clipped\nto task_step) plus the kinetostatic "
                      "safety field of the swept capsules; q (rad), qd (rad/s),\nq_f (rad), "
                      "obstacles as manipulator_rows takes them (m).")
    fallback = [
        CFunction(evasive_qp_function(robot, cfg, name=f"{NAME}_evasive"),
                  "The one-step evasive acceleration u (rad/s^2), safety rows softened "
                  "(the last resort before\nbraking): q (rad), qd (rad/s), q_f (rad), E "
                  "and H as manipulator_rows returns them.", qp_outputs=robot.n),
        CFunction(braking_function(robot, cfg, f"{NAME}_brake"),
                  "Maximal braking u = -sign(qd) min(a_max, |qd| / Ts) (rad/s^2) from qd "
                  "(rad/s)."),
    ]
    return {
        "dodge": generate_library([dodge], out / FOLDERS["dodge"], f"{NAME}_dodge",
                                  test_cases=cases, force=force),
        "fallback": generate_library(fallback, out / FOLDERS["fallback"],
                                     f"{NAME}_fallback", test_cases=cases,
                                     daqp_source_path=daqp_source, force=force),
    }


def _write_top_level(out: Path, recording: Recording) -> None:
    """The Makefile over the five folders and a README naming their headers."""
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


#: options of ``hmpc export manipulator`` (this module is the problem file it loads)
OPTIONS = {
    "robot": Option("yumi_left", str, f"robot: {robot_help()}"),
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
           record_s: float = 12.0, tree: str = cexport.DEFAULT_TREE) -> str:
    """``hmpc export manipulator --out DIR``: :func:`export_manipulator`; a summary."""
    from robots import load_robot
    from robots.human import load_scenario

    if name not in (None, NAME):
        raise ModelError(f"the manipulator export's C prefix is {NAME!r} (its parts are "
                         f"{NAME}_step, {NAME}_recovery_step, {NAME}_rows, {NAME}_dodge, "
                         f"{NAME}_evasive, {NAME}_brake); drop --name")
    gens = export_manipulator(out, load_robot(robot), scenario=load_scenario(scenario),
                              t_max=record_s, daqp_source=daqp_source, build=build,
                              tree=tree)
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
