"""Project-wide pytest options."""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--slow",
        action="store_true",
        help="also run the tests marked 'slow' (minutes each); they are skipped without it",
    )
    parser.addoption(
        "--sitl",
        action="append",
        default=[],
        metavar="URL",
        help="MAVSDK URL of a running PX4 SITL instance (repeat for several); "
        "tests marked 'sitl' are skipped without it",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.getoption("--slow"):
        skip_slow = pytest.mark.skip(reason="minutes long: run with --slow")
        for item in items:
            if "slow" in item.keywords:
                item.add_marker(skip_slow)
    if config.getoption("--sitl"):
        return
    skip = pytest.mark.skip(reason="needs a running PX4 SITL: pass --sitl udpin://127.0.0.1:14540")
    for item in items:
        if "sitl" in item.keywords:
            item.add_marker(skip)
