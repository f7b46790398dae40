"""pytest fixtures for tests that fly against the mock fleet.

Registered as the ``sitl_mock`` plugin (entry point ``pytest11``), so the fixtures are there
in every test; without the registration, import them into a test module or conftest
(``from sitl_mock.pytest_plugin import mock_fleet``).

- ``mock_fleet(count=None, **kw)``: :meth:`sitl_mock.testing.MockFleet.start` with its
  arguments (``mission=``, ``config=``, ``faults=``, ``tlog=``, ``log=``...).
- ``fast_fleet(mission=None, **kw)``: the same with sped-up vehicles (of ``autopilot=``'s
  firmware, PX4 by default; a ``config=`` given wins), mission first.

Every fleet a test started is stopped at teardown, and an internal error of any of them (an
exception in the fleet's loop or in a message handler) fails the test.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from sitl_mock.mission import MockMission
from sitl_mock.ports import MockFleetError
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig

__all__ = ["FleetFactory", "fast_fleet", "mock_fleet"]

#: What the fixtures yield: start a fleet, get it back.
FleetFactory = Callable[..., MockFleet]


class _Fleets:
    """The fleets one test started."""

    def __init__(self) -> None:
        self.started: list[MockFleet] = []

    def start(self, count: int | None = None, **kw: Any) -> MockFleet:
        fleet = MockFleet.start(count, **kw)
        self.started.append(fleet)
        return fleet

    def stop_all(self) -> None:
        """Stop every fleet (all of them, whatever fails); raise what went wrong."""
        errors: list[str] = []
        failures: list[BaseException] = []
        for fleet in self.started:
            try:
                errors += fleet.stop()["errors"]
            except MockFleetError as e:
                failures.append(e)
        if failures:
            raise failures[0]
        if errors:
            raise MockFleetError(f"mock fleet errors: {errors}")


@pytest.fixture
def mock_fleet() -> Iterator[FleetFactory]:
    """A factory: ``fleet = mock_fleet(3, config=VehicleConfig.fast())`` starts an in-process
    fleet; every fleet started is stopped at teardown, and internal errors of a fleet fail
    the test."""
    fleets = _Fleets()
    yield fleets.start
    fleets.stop_all()


@pytest.fixture
def fast_fleet() -> Iterator[FleetFactory]:
    """A factory: ``fleet = fast_fleet(mission_path, tlog=None)`` starts an in-process fleet of
    sped-up vehicles (quick climbs and landings); stopped at teardown, and internal errors of
    a fleet fail the test."""
    fleets = _Fleets()

    def start(mission: str | Path | MockMission | None = None, **kw: Any) -> MockFleet:
        if kw.get("autopilot") is None:
            kw.setdefault("config", VehicleConfig.fast())
        else:
            kw.setdefault("fast", True)
        return fleets.start(mission=mission, **kw)

    yield start
    fleets.stop_all()
