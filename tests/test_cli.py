"""The hmpc command on the problem bank."""

import json
import subprocess
import sys

import pytest

from toolbox.cli import main


def test_solve_json(capsys):
    code = main(["solve", "problems/bemporad_morari.py", "--backend", "daqp", "--horizon", "5",
                 "--x0", "1,0", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert {"status", "cost", "u0", "modes", "solve_time_s"} <= set(out)
    assert out["status"] == "optimal"
    assert out["cost"] == pytest.approx(1.50477305, rel=1e-6)
    assert len(out["modes"]) == 5


def test_solve_help_lists_problem_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["solve", "problems/bemporad_morari.py", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--horizon" in text and "--x0" in text and "--backend" in text


def test_unknown_backend_is_a_clear_error(capsys):
    code = main(["solve", "bemporad_morari", "--backend", "nope"])
    assert code == 2
    assert "nope" in capsys.readouterr().err


def test_simulate_writes_results(tmp_path):
    out = tmp_path / "bm"
    proc = subprocess.run([sys.executable, "-m", "toolbox.cli", "simulate", "bemporad_morari",
                           "--steps", "8", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 8 and metrics["optimal_steps"] == 8
    assert max(abs(v) for v in metrics["final_state"]) < 0.05  # regulated to the origin
    assert (out / "closed_loop.png").stat().st_size > 10_000
