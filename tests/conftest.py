"""Shared fixtures: the MIQP backends, skipped with a printed reason when unusable.

* ``backend`` — parametrised over every registered backend; a backend that is not
  installed (or whose licence refuses to solve) is skipped with the reason;
* the ``gurobi`` marker — tests that need gurobipy and a working licence;
* the pytest header lists which backends run and why the others do not;
* ``yumi`` and ``paper`` — the default robot and the paper's scenario, per module;
* before anything else, the compiled backend ``cbnb`` is prepared: DAQP's C sources are
  fetched once per machine (``pip download``, about 16 s) and the library built, so that
  a fresh machine runs the cbnb and compiled-path tests instead of skipping them (the
  backend itself never downloads at solve time).
"""

from __future__ import annotations

import pytest

from tests.backend_kinds import milp_only
from toolbox.backends import BACKENDS, backend_status, native
from toolbox.errors import BackendNotInstalledError


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "gurobi: needs gurobipy and a licence")
    config.addinivalue_line("markers", "bonmin: needs CasADi's bonmin plugin")
    _prepare_cbnb()


def _prepare_cbnb() -> None:
    """Fetch DAQP's sources (once per machine) and build the cbnb library (once per
    source and compiler); a failure is left to the report header and the skips."""
    try:
        native.library(download=True)
    except BackendNotInstalledError:
        pass


def pytest_report_header(config: pytest.Config) -> list[str]:
    lines = ["MIQP backends:"]
    for name, (ok, why) in backend_status().items():
        lines.append(f"  {name:<12} {'available' if ok else 'SKIPPED'}: {why}")
    return lines


def _skip_reason(name: str) -> str | None:
    ok, why = backend_status()[name]
    return None if ok else f"backend {name!r} unavailable: {why}"


def pytest_collection_modifyitems(config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    for marker in ("gurobi", "bonmin"):
        reason = _skip_reason(marker)
        if reason is None:
            continue
        for item in items:
            if marker in item.keywords:
                item.add_marker(pytest.mark.skip(reason=reason))


def _param(name: str):
    marks = [getattr(pytest.mark, name)] if name in ("gurobi", "bonmin") else []
    return pytest.param(name, id=name, marks=marks)


@pytest.fixture(params=[_param(name) for name in BACKENDS])
def backend(request: pytest.FixtureRequest) -> str:
    """Name of one usable MIQP backend (skips the test for an unusable one, and for one
    that solves MILPs only: tests/test_norm_costs.py runs those)."""
    reason = _skip_reason(request.param)
    if reason is not None:
        pytest.skip(reason)
    if milp_only(request.param):
        pytest.skip(f"backend {request.param!r} solves MILPs only (H = 0); "
                    "tests/test_norm_costs.py runs it")
    return request.param


@pytest.fixture(scope="module")
def yumi():
    """YuMi's left arm, the paper's robot."""
    from robots import load_robot

    return load_robot("yumi_left")


@pytest.fixture(scope="module")
def paper():
    """The paper scenario."""
    from robots.human import load_scenario

    return load_scenario("paper")
