"""The ``hmpc`` command line.

    hmpc solve FILE|NAME [problem options] [--backend B] [--formulation F] [--json]
    hmpc simulate FILE|NAME [problem options] [--steps K] [--out DIR]
    hmpc inspect FILE|NAME [problem options]      big-M provenance and MLD matrices
    hmpc export FILE|NAME [problem options] --out DIR [--name C] [--no-build]
                                                  one MPC step as C (docs/export.md)
    hmpc backends                                 installed MIQP (and MILP) backends

A problem file declares its own options (``OPTIONS``); ``hmpc solve FILE --help`` lists
them.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys

import numpy as np

from .errors import HybridError, ModelError
from .problem_file import load_problem_module, options_of

PROBLEM_COMMANDS = ("solve", "simulate", "inspect", "export")


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", default="daqp",
                        help="MIQP backend (default daqp; `hmpc backends` lists them, "
                             "highs is for MILPs only)")
    parser.add_argument("--formulation", default="condensed", choices=("condensed", "sparse"),
                        help="horizon unrolling (default condensed)")
    parser.add_argument("--time-limit", type=float, default=None,
                        help="time limit per MIQP solve, s")
    parser.add_argument("--no-presolve", action="store_true", help="skip MIQP presolve")
    parser.add_argument("--no-eliminate", action="store_true",
                        help="keep factors that enter only through a product")


def _problem_parser(command: str, spec: str, module) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"hmpc {command} {spec}",
                                     description=(module.__doc__ or "").strip().split("\n")[0])
    for name, opt in options_of(module).items():
        parser.add_argument(f"--{name.replace('_', '-')}", dest=name, default=opt.default,
                            type=opt.parse, help=f"{opt.help} (default {opt.default})")
    _common(parser)
    if command == "solve":
        parser.add_argument("--json", action="store_true", help="print the solution as JSON")
        parser.add_argument("--previous", default=None, type=_floats,
                            help="binaries applied at the previous step, comma separated, "
                                 "for the switching penalties that compare with it (see "
                                 "HybridMPC.previous_names); default: none (a first step)")
        parser.add_argument("--verbose", action="store_true",
                            help="also print the backend's own message and the certificate")
    if command == "simulate":
        parser.add_argument("--out", default=None, help="folder for metrics, trajectory, figure")
        parser.add_argument("--quiet", action="store_true", help="no progress line")
    if command == "export":
        parser.add_argument("--out", required=True, help="folder for the C sources")
        parser.add_argument("--name", default=None,
                            help="C prefix of <name>_step (default: the problem's name)")
        parser.add_argument("--daqp-source", default=None,
                            help="DAQP 0.11 source tree or sdist (default: pip download, "
                                 "cached in ~/.cache/hmpc)")
        parser.add_argument("--no-build", action="store_true",
                            help="only write the sources (no make, no make check)")
        from .export.generate import DEFAULT_TREE, TREES

        parser.add_argument("--tree", default=DEFAULT_TREE, choices=TREES,
                            help="branch and bound of the exported step: hmpc, the "
                                 "toolbox's stage-wise tree over DAQP's QPs (backend "
                                 "cbnb's); daqp, DAQP's own (default %(default)s)")
    return parser


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--x0 -4,0`` as ``--x0=-4,0``: argparse takes a value that starts with ``-`` and
    is not a plain number for an option, and refuses it."""
    takes_value = {s for a in parser._actions if a.nargs is None and a.option_strings
                   and not isinstance(a, (argparse._StoreTrueAction,
                                          argparse._StoreFalseAction))
                   for s in a.option_strings}
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok in takes_value and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _build(module, args, opts):
    from .mpc import HybridMPC

    values = {name: getattr(args, name) for name in opts}
    problem = module.build(**values)
    mpc = HybridMPC(problem.system, problem.cost, problem.horizon,
                    formulation=args.formulation, backend=args.backend,
                    presolve=not args.no_presolve, eliminate=not args.no_eliminate,
                    time_limit=args.time_limit)
    return problem, mpc


def cmd_solve(module, args, opts) -> int:
    """Solve one MPC problem and print the solution."""
    problem, mpc = _build(module, args, opts)
    sol = mpc.solve(problem.x0, problem.params_at(0), previous=args.previous)
    out = {
        "status": sol.status.value,
        "meaning": sol.status.meaning,
        "cost": float(sol.cost) if np.isfinite(sol.cost) else None,
        "u0": mpc.first_input(sol).tolist() if sol.ok else None,
        "input_names": mpc.input_names,
        "modes": np.asarray(sol.modes).tolist(),
        "mode_names": list(mpc.qp.binary_names),
        "solve_time_s": sol.solve_time_s,
        "nodes": sol.nodes,
        "backend": sol.backend,
        "formulation": args.formulation,
        "horizon": problem.horizon,
        "x0": np.asarray(problem.x0).tolist(),
        "message": sol.message,
        "certificate": None if sol.certificate is None else sol.certificate.to_dict(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(_human(out, verbose=args.verbose))
    return 0 if sol.ok or sol.status.value == "infeasible" else 1


def _human(out: dict, verbose: bool) -> str:
    """The solution for a reader: the status and what it means, the numbers; the
    backend's own message and the certificate only with ``verbose``."""
    lines = [f"{'status':>13}: {out['meaning']}"]
    for key in ("cost", "u0", "modes", "mode_names", "backend", "formulation", "horizon",
                "x0"):
        lines.append(f"{key:>13}: {out[key]}")
    lines.append(f"{'solve time':>13}: {out['solve_time_s'] * 1e3:.2f} ms "
                 f"({out['nodes']} nodes)")
    if verbose:
        lines.append(f"{'message':>13}: {out['message']}")
        for key, value in (out["certificate"] or {}).items():
            lines.append(f"{key:>13}: {value}")
    return "\n".join(lines)


def cmd_simulate(module, args, opts) -> int:
    """Run a closed loop and write its results."""
    from .simulate import simulate

    problem, mpc = _build(module, args, opts)
    if isinstance(problem.steps, bool) or not isinstance(problem.steps, (int, np.integer)) \
            or problem.steps < 1:
        raise ModelError(f"--steps must be a whole number of closed-loop steps >= 1, got "
                         f"{problem.steps!r}")
    logdata = simulate(mpc, problem.x0, problem.steps, plant=problem.plant,
                       params=problem.params_at, progress=not args.quiet)
    if args.out:
        metrics = logdata.save(args.out)
        print(f"wrote {args.out}/metrics.json, trajectory.npz, closed_loop.png")
    else:
        metrics = logdata.metrics()
    print(json.dumps(metrics, indent=2))
    return 0


def cmd_inspect(module, args, opts) -> int:
    """Print where every big-M (and norm bound) came from and the MLD matrices."""
    problem, mpc = _build(module, args, opts)
    print("big-M provenance:")
    print(mpc.big_m_report())
    if mpc.norms:
        print("\nnorm terms (auxiliary variables, rows, bounds):")
        print(mpc.norm_report())
    print()
    print(mpc.mld(problem.params_at(0)))
    q = mpc.miqp(problem.x0, problem.params_at(0))
    print(f"\nMIQP at x0: {q.n} variables ({q.binary.size} binary), {q.m} rows")
    return 0


def cmd_export(module, args, opts) -> int:
    """Write (and build and check) the C code of one MPC step."""
    from . import export

    if hasattr(module, "export"):
        # a problem that exports more than its MPC step (the manipulator: its safety
        # rows and recovery step too) does it itself
        values = {name: getattr(args, name) for name in opts}
        print(module.export(args.out, name=args.name, daqp_source=args.daqp_source,
                            build=not args.no_build, tree=args.tree, **values))
        return 0
    problem, mpc = _build(module, args, opts)
    name = args.name or problem.name
    gen = export.generate(mpc, args.out, name, daqp_source_path=args.daqp_source,
                          params=problem.params_at(0), tree=args.tree)
    print(f"{'wrote' if gen.regenerated else 'unchanged (same hash)'}: {gen.out_dir} "
          f"({len(gen.files)} files, hash {gen.digest[:12]})")
    if not args.no_build:
        log = export.build(args.out, check=True)
        print("\n".join(ln for ln in log.splitlines()
                        if ln.startswith(("matched", "step time"))))
    return 0


def cmd_backends() -> int:
    """List the MIQP backends and whether they are installed."""
    from .backends import BACKENDS, available_backends

    avail = set(available_backends())
    for name, entry in BACKENDS.items():
        mark = "installed" if name in avail else "missing"
        print(f"{name:12s} {mark:10s} {getattr(entry, 'description', '')}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hmpc``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    top = argparse.ArgumentParser(prog="hmpc", description=__doc__.split("\n")[0],
                                  add_help=False)
    top.add_argument("command", nargs="?",
                     help="solve, simulate, inspect, export, backends")
    top.add_argument("-h", "--help", action="store_true")
    known, rest = top.parse_known_args(argv[:1])
    if known.command in (None,) or (known.help and not known.command):
        print(__doc__)
        return 0
    try:
        if known.command == "backends":
            return cmd_backends()
        if known.command in PROBLEM_COMMANDS:
            if len(argv) < 2 or argv[1].startswith("-"):
                print(f"usage: hmpc {known.command} FILE|NAME [options]; e.g. hmpc "
                      f"{known.command} problems/bemporad_morari.py --help", file=sys.stderr)
                return 2
            spec = argv[1]
            module = load_problem_module(spec)
            opts = options_of(module)
            parser = _problem_parser(known.command, spec, module)
            args = parser.parse_args(join_negative_values(parser, argv[2:]))
            return {"solve": cmd_solve, "simulate": cmd_simulate, "inspect": cmd_inspect,
                    "export": cmd_export}[known.command](module, args, opts)
        from . import extensions

        return extensions.dispatch(known.command, argv[1:])
    except HybridError as err:
        print(f"hmpc: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
