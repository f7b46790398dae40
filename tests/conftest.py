"""Project-wide pytest options: ``--slow`` and the SITL suites' ``--sitl``."""

from __future__ import annotations

import pytest

AUTOPILOTS = ("px4", "ardupilot")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--slow",
        action="store_true",
        help="also run the tests marked 'slow' (minutes each); they are skipped without it",
    )
    parser.addoption(
        "--sitl",
        choices=AUTOPILOTS,
        default=None,
        help="run the SITL suite of this autopilot (tests/sitl), against the instances a SITL "
        "launcher started beside pytest; tests marked 'sitl' are skipped without it",
    )
    parser.addoption(
        "--sitl-root",
        default=None,
        metavar="DIR",
        help="the SITL launcher's root (its run/ folder holds the instances' pid files)",
    )
    parser.addoption(
        "--sitl-launcher",
        default=None,
        metavar="PATH",
        help="the SITL launcher the suite runs inside (px4-sitl): an instance whose sensors "
        "turn unhealthy between tests is restarted with it",
    )
    parser.addoption(
        "--sitl-required",
        action="store_true",
        help="with --sitl: no autopilot answering is a failure, not a skip (for CI)",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "sitl(autopilot): needs real SITL instances of that autopilot (--sitl)"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.getoption("--slow"):
        skip_slow = pytest.mark.skip(reason="minutes long: run with --slow")
        for item in items:
            if "slow" in item.keywords:
                item.add_marker(skip_slow)
    chosen = config.getoption("--sitl")
    for item in items:
        mark = item.get_closest_marker("sitl")
        if mark is None:
            continue
        wanted = mark.args[0] if mark.args else None
        if chosen is None:
            item.add_marker(
                pytest.mark.skip(
                    reason=f"needs {wanted} SITL: run inside its launcher with --sitl {wanted}"
                )
            )
        elif wanted != chosen:
            reason = f"a {wanted} test; this run is --sitl {chosen}"
            item.add_marker(pytest.mark.skip(reason=reason))
