"""Every example in README.md and docs/*.md runs as written; docs/api.md is up to date.

Each page runs as one sequence, in the order of the page, in a fresh folder that sees
the repository's ``problems``, ``robots`` and ``docs`` (so relative paths such as
``problems/bemporad_morari.py`` work and ``results/...`` lands in the folder):

* a ```python block is executed, all blocks of a page in one namespace;
* a fenced block whose info string has ``file=NAME`` (```xml file=my_arm.urdf) is written
  to NAME, for the blocks after it to use;
* every command of a ```bash block is either an ``hmpc`` command, run through
  ``toolbox.cli.main`` (the entry-point dispatch of the installed ``hmpc``) and required
  to exit with 0, or listed in :data:`NOT_RUN` with the reason.

Blocks of other languages (text, pycon, c, ...) are output or reference, not examples.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: commands of ```bash blocks that the suite does not run, and why (prefix match)
NOT_RUN = {
    "python3 -m venv": "creates the user's environment; the suite runs inside one",
    ". .venv/bin/activate": "activates the user's environment",
    "pip install": "installs the package; the suite runs on the installed package",
    "python -m pytest": "the test suite itself",
    "python benchmarks/manipulator_step.py": "a benchmark over whole runs (minutes); "
                                             "benchmarks never run in the tests",
    "python benchmarks/comparison.py": "150 whole runs (about half an hour); benchmarks "
                                       "never run in the tests",
    "python benchmarks/horizon_study.py": "90 scripted and 1600 random whole runs (hours); "
                                          "benchmarks never run in the tests",
    "hmpc compare manipulator --scenario cross_path --out results/cross_path":
        "five controllers to completion (about a minute)",
    "hmpc compare manipulator --scenario paper --set corrective_limits=task":
        "five controllers to completion (about a minute)",
    "hmpc compare manipulator --scenario paper --out results/paper":
        "the whole paper scenario, five controllers to completion (about a minute); "
        "docs/quickstart.md runs the same command with --t-max 1",
    "hmpc compare manipulator --scenario repeated_reach --out results/rr":
        "five controllers to completion on a 40 s task (more than a minute)",
    "hmpc compare manipulator --robot panda --scenario paper --out results/panda":
        "five controllers to completion with Panda (more than a minute)",
    "hmpc run manipulator --scenario repeated_reach --controller hybrid --out results/rr":
        "a whole 40 s task; docs/manipulator.md runs hmpc run with --t-max",
    "hmpc run manipulator --robot panda --scenario path/to/my_scenario.json":
        "path/to/my_scenario.json stands for the reader's file; docs/manipulator.md runs "
        "a scenario file it writes",
    "hmpc sweep manipulator --runs 200 --controllers hybrid,one_step --seed 1000":
        "200 full runs of 60 s (about half an hour on 2 cores); tests/test_sweep.py runs a "
        "200-run sweep of short episodes and docs/safety.md a 2-run one",
    "hmpc sweep manipulator --runs 1000": "1000 full runs (hours on 2 cores)",
    "hmpc sweep manipulator ...": "elides the options of the sweep above it",
    "dask scheduler": "starts a long-lived server (the cluster recipe); tests/test_sweep.py "
                      "runs a sweep on a scheduler it starts and stops",
    "dask worker": "a long-lived worker of that recipe's scheduler",
    "export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False": "sets the recipe's dask "
        "settings in the shell; tests/test_sweep.py checks the sweep's own cluster runs "
        "with them",
    "hmpc sweep manipulator --runs 6 --controllers nominal,ssm": "needs the recipe's "
                                                                 "scheduler and workers",
    "hmpc sweep manipulator --runs 100": "100 runs (minutes); the 2-run sweep of "
                                         "docs/safety.md runs the same code",
    "for f in 1 1.5 2 3; do": "a shell loop over four 100-run sweeps (minutes each)",
    "for f in 1 2.7; do": "a shell loop over two 1000-episode sweeps under the shield and "
                          "two without (about an hour in all on 2 cores)",
    "done": "the end of that shell loop",
    "for s in paper repeated_reach cross_path reach_across pass_by; do":
        "a shell loop over ten compares under the shield and without (about 10 minutes)",
    "hmpc compare manipulator --scenario $s": "the body of that loop",
    "hmpc compare manipulator --scenario paper --set shield=true":
        "five controllers to completion under the shield (about a minute)",
    "hmpc sweep manipulator --runs 30": "shielded sweeps of 30 episodes x 5 controllers "
                                        "(minutes to half an hour)",
    "python benchmarks/shield_": "benchmarks of the shield (minutes); benchmarks never run "
                                 "in the tests",
    "python benchmarks/terminal_": "benchmarks of the braking terminal row (minutes to an "
                                   "hour); benchmarks never run in the tests",
    "hmpc run manipulator --robot my_arm.urdf --actuated j1,j2,j3":
        "my_arm.urdf and j1,j2,j3 stand for the reader's robot; docs/manipulator.md runs "
        "the same options on a URDF it writes",
}

#: ```python blocks not run, by (page, first line), and why
PYTHON_NOT_RUN = {
    ("export.md", "from toolbox import export"):
        "a fragment (system, cost, horizon and x0 are the reader's problem) that builds C "
        "code with gcc; tests/test_export.py runs the same calls end to end",
}

_FENCE = re.compile(r"^```([^\s`]*)([^\n]*)\n(.*?)^```[ \t]*$", flags=re.S | re.M)


@dataclass(frozen=True)
class Block:
    """One fenced block of a page."""

    lang: str
    info: str
    code: str
    line: int


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a markdown page, in order."""
    text = path.read_text()
    return [Block(m.group(1), m.group(2).strip(), m.group(3),
                  text.count("\n", 0, m.start()) + 1) for m in _FENCE.finditer(text)]


def commands(code: str) -> list[str]:
    """The commands of a bash block: one per line, split at ``&&``, comments removed."""
    out = []
    for line in re.sub(r"\\\n\s*", " ", code).splitlines():   # join continued lines
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out += [part.strip() for part in line.split("&&")]
    return out


def reason_not_run(command: str) -> str | None:
    """Why ``command`` is not run, or None when it must be run."""
    return next((why for prefix, why in NOT_RUN.items() if command.startswith(prefix)), None)


def run_hmpc(command: str) -> int:
    """``hmpc ...`` in this process, through the same dispatch as the console script."""
    from toolbox.cli import main

    try:
        return main(shlex.split(command)[1:])
    except SystemExit as done:          # --help
        return int(done.code or 0)


def run_page(path: Path, workdir: Path) -> dict:
    """Run every example of a page in ``workdir``; returns the namespace of its python."""
    for name in ("problems", "robots", "docs"):
        if not (workdir / name).exists():
            (workdir / name).symlink_to(ROOT / name)
    namespace: dict = {"__name__": f"docs_{path.stem}"}
    old = Path.cwd()
    os.chdir(workdir)
    try:
        for block in blocks(path):
            where = f"{path.name}:{block.line}"
            file = re.search(r"\bfile=(\S+)", block.info)
            if file:
                Path(file.group(1)).write_text(block.code)
            elif block.lang == "python":
                first = block.code.strip().splitlines()[0]
                if (path.name, first) in PYTHON_NOT_RUN:
                    continue
                exec(compile(block.code, where, "exec"), namespace)  # noqa: S102
            elif block.lang == "bash":
                for command in commands(block.code):
                    if reason_not_run(command):
                        continue
                    assert command.startswith("hmpc "), (
                        f"{where}: `{command}` is neither an hmpc command nor listed in "
                        "NOT_RUN with the reason it is not run")
                    assert run_hmpc(command) == 0, f"{where}: `{command}` failed"
    finally:
        os.chdir(old)
    return namespace


# ---- what each page must have produced -------------------------------------------------

def _readme(ns: dict, out: Path, text: str, printed: str) -> None:
    sol, mpc = ns["sol"], ns["mpc"]
    assert abs(sol.cost - 1.50111586) < 1e-6
    assert abs(mpc.first_input(sol)[0] + 0.40532483) < 1e-6
    assert abs(ns["u0"][0] + 0.40532483) < 1e-6
    assert (out / "results" / "bm" / "metrics.json").is_file()


def _quickstart(ns: dict, out: Path, text: str, printed: str) -> None:
    sol = ns["sol"]
    assert sol.status.value == "optimal" and round(sol.cost, 4) == 17.6916
    assert ns["np"].rint(sol.variables["boost"]).ravel().tolist() == [1, 0, 0, 0]
    assert ns["mpc"].big_m_report() in text            # the report printed on the page
    first = json.loads((out / "results" / "first" / "metrics.json").read_text())
    assert first["controller"] == "hybrid" and first["contacts"] == 0
    for name in ("report.md", "report.html", "compare.png", "comparison.md",
                 "ssm/joints.png"):
        assert (out / "results" / "quick" / name).is_file(), name


def _tutorial(ns: dict, out: Path, text: str, printed: str) -> None:
    assert ns["mpc"].big_m_report() in text            # the report printed on the page
    assert round(ns["sol"].cost, 4) == 13.0935
    assert {"daqp", "enumeration", "bonmin"} <= {b for b, _ in ns["results"]}
    assert ns["l1"].norm_report() in text              # the report printed on the page
    assert {"highs", "daqp", "enumeration"} <= {b for b, _ in ns["l1_results"]}
    assert abs(ns["sol1"].cost - ns["reference"]) < 1e-6 * (1 + ns["reference"])
    for folder in ("heating", "heating_cli"):
        assert (out / "results" / folder / "closed_loop.png").is_file()


def _manipulator(ns: dict, out: Path, text: str, printed: str) -> None:
    assert ns["arm"].actuated == ("yaw", "shoulder", "elbow")
    assert "joint 'wrist' does not exist in model 'my_arm'" in printed
    assert "above the bound 2.000 m/s" in printed
    for name in ("report.html", "compare.png", "hybrid/joints.png", "scaling/metrics.json"):
        assert (out / "results" / "cmp" / name).is_file(), name
    assert (out / "results" / "fast" / "distance.png").is_file()


CHECKS = {"README.md": _readme, "quickstart.md": _quickstart, "tutorial.md": _tutorial,
          "manipulator.md": _manipulator}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_example_of_the_page_runs(page, tmp_path, capsys):
    ns = run_page(page, tmp_path)
    check = CHECKS.get(page.name)
    if check:
        check(ns, tmp_path, page.read_text(), capsys.readouterr().out)


def test_every_bash_command_is_run_or_listed_with_a_reason():
    seen_prefixes, unknown = set(), []
    for page in PAGES:
        for block in blocks(page):
            if block.lang != "bash":
                continue
            for command in commands(block.code):
                hits = [p for p in NOT_RUN if command.startswith(p)]
                seen_prefixes.update(hits)
                if not hits and not command.startswith("hmpc "):
                    unknown.append(f"{page.name}: {command}")
    assert not unknown, f"commands neither run nor listed in NOT_RUN: {unknown}"
    stale = set(NOT_RUN) - seen_prefixes
    assert not stale, f"NOT_RUN lists commands that no page has any more: {sorted(stale)}"
    pages = {(p.name, b.code.strip().splitlines()[0]) for p in PAGES for b in blocks(p)
             if b.lang == "python"}
    assert set(PYTHON_NOT_RUN) <= pages, "PYTHON_NOT_RUN lists blocks no page has any more"


def test_the_bash_classification_reads_commands_as_a_shell_does():
    code = "pip install -e . && hmpc backends   # list them\n# a comment\nhmpc solve x.py\n"
    assert commands(code) == ["pip install -e .", "hmpc backends", "hmpc solve x.py"]
    assert reason_not_run("pip install -e .") and reason_not_run("hmpc backends") is None


def test_relative_links_of_the_pages_resolve():
    broken = []
    for page in PAGES:
        text = _FENCE.sub("", page.read_text())
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:|#", target):
                continue
            if not (page.parent / target.split("#")[0]).exists():
                broken.append(f"{page.name}: {target}")
    assert not broken, f"links to missing files: {broken}"


def test_every_docs_page_is_reachable_from_the_readme():
    readme = (ROOT / "README.md").read_text()
    for page in (ROOT / "docs").glob("*.md"):
        assert f"docs/{page.name}" in readme, f"README.md does not link docs/{page.name}"


def _gen_api():
    spec = importlib.util.spec_from_file_location("gen_api", ROOT / "docs" / "gen_api.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_api_reference_is_up_to_date():
    gen = _gen_api()
    assert (ROOT / "docs" / "api.md").read_text() == gen.render(), (
        "docs/api.md is out of date with the docstrings: run `python docs/gen_api.py`")


def test_api_reference_covers_the_public_api():
    gen = _gen_api()
    text = gen.render()
    for name in ("HybridSystem", "HybridMPC", "simulate", "load_robot", "load_scenario",
                 "ControllerConfig", "write_report", "available_backends"):
        assert f"`{name}`" in text, name
    md = gen.docstring_markdown("One line.\n\nParameters\n----------\nx : float\n"
                                "    Position, m.\n\n>>> f(1)\n2\n")
    assert "**Parameters**" in md and "- `x` : float\n  Position, m." in md
    assert "```pycon\n>>> f(1)\n2\n```" in md
