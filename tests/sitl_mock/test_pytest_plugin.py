"""The fixtures of :mod:`sitl_mock.pytest_plugin`, run by an inner pytest: fleets stopped at
teardown, and a mock error (here a handler that raises) failing the test that met it."""

from __future__ import annotations

import pytest

pytest_plugins = ["pytester"]

INNER = """
import socket

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.pytest_plugin import fast_fleet, mock_fleet

STARTED = []


def test_fast_fleet_is_fast(fast_fleet):
    fleet = fast_fleet(count=2)
    STARTED.append(fleet)
    fleet.wait_ready(5.0)
    assert fleet.system_ids == [1, 2]
    assert fleet.state(1).params["MPC_TKO_SPEED"] == 5.0
    copters = fast_fleet(count=2, autopilot={2: "ardupilot"})
    copters.wait_ready(5.0)
    assert [copters.state(s).autopilot for s in (1, 2)] == ["px4", "ardupilot"]
    assert copters.state(2).params["WPNAV_SPEED_UP"] == 500.0, "sped up, as its own flavour"


def test_a_handler_that_raises_fails_the_test(mock_fleet, monkeypatch):
    assert STARTED[0].summary is not None, "the last test's fleet was stopped"
    fleet = mock_fleet(1)

    def broken(*args):
        raise RuntimeError("a bug in a handler")

    monkeypatch.setattr(fleet.fleet.link(1).vehicle, "note_heartbeat", broken)
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), fleet.vehicle(1).address)
    fleet.wait_for(lambda f: bool(f.fleet.errors), 2.0, "the error")
"""


@pytest.mark.timeout(60)
def test_fixtures_stop_fleets_and_fail_on_mock_errors(pytester: pytest.Pytester) -> None:
    pytester.makeini(
        "[pytest]\nasyncio_default_fixture_loop_scope = function\nfilterwarnings = error\n"
    )
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider", "-q")
    result.assert_outcomes(passed=2, errors=1)
    result.stdout.fnmatch_lines(["*mock fleet errors:*HEARTBEAT handler*a bug in a handler*"])
