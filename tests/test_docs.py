"""Examples in README.md run as written."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_readme_examples_run_and_give_the_stated_optimum(capsys):
    blocks = _python_blocks(ROOT / "README.md")
    assert blocks, "README.md has no python example"
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102
    sol, mpc = namespace["sol"], namespace["mpc"]
    assert abs(sol.cost - 1.50111586) < 1e-6
    assert abs(mpc.first_input(sol)[0] + 0.40532483) < 1e-6
    assert "product" in capsys.readouterr().out
