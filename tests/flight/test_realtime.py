"""``--realtime-priority``: the control loop SCHED_FIFO, the watchdog one above, as before
after; a priority this process may not take is one line before anything is connected."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from apf_mav.cli import main
from apf_mav.errors import UsageError
from apf_mav.flight import Flight, check_realtime, fly
from apf_mav.flight.realtime import realtime
from apf_mav.mission import Mission
from tests.flight.helpers import FleetFactory, MissionFactory
from tests.support.paths import MISSIONS

PRIORITY = 10


def _refusal() -> str | None:
    try:
        check_realtime(PRIORITY)
    except UsageError as e:
        return str(e)
    return None


needs_fifo = pytest.mark.skipif(
    _refusal() is not None, reason=f"SCHED_FIFO not permitted here: {_refusal()}"
)


def _policy(tid: int) -> tuple[int, int]:
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


@pytest.mark.parametrize("priority", [0, 99, -3])
def test_a_priority_out_of_range_is_one_line_naming_the_flag(priority: int) -> None:
    with pytest.raises(UsageError) as err:
        check_realtime(priority)
    assert str(err.value) == (
        f"--realtime-priority {priority}: must be from 1 to 98 (the watchdog runs one above)"
    )


def test_a_refusal_names_what_is_missing_and_changes_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    before = _policy(0)

    def refuse(tid: int, policy: int, param: os.sched_param) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(UsageError, match=r"may not use SCHED_FIFO at 11 \(needs CAP_SYS_NICE"):
        check_realtime(PRIORITY)
    assert _policy(0) == before


def test_the_cli_refuses_a_bad_priority_in_one_line_before_connecting(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(["fly", str(MISSIONS / "formation.yaml"), "--mock", "--realtime-priority", "0"])
    out, err = capsys.readouterr()
    assert code == 2
    assert "mock fleet" not in out  # nothing was started
    assert err.strip().splitlines() == [
        "error: --realtime-priority 0: must be from 1 to 98 (the watchdog runs one above)"
    ]


@needs_fifo
def test_inside_the_loop_and_the_watchdog_are_fifo_and_as_before_after() -> None:
    stop = threading.Event()
    watchdog = threading.Thread(target=stop.wait)
    watchdog.start()
    assert watchdog.native_id is not None
    try:
        mine, its = _policy(0), _policy(watchdog.native_id)
        with realtime(PRIORITY, watchdog):
            assert _policy(0) == (os.SCHED_FIFO, PRIORITY)
            assert _policy(watchdog.native_id) == (os.SCHED_FIFO, PRIORITY + 1)
        assert (_policy(0), _policy(watchdog.native_id)) == (mine, its)
        with pytest.raises(RuntimeError), realtime(PRIORITY, watchdog):
            raise RuntimeError("the flight failed")
        assert (_policy(0), _policy(watchdog.native_id)) == (mine, its)
        with realtime(None, watchdog):
            assert _policy(0) == mine
    finally:
        stop.set()
        watchdog.join()


@pytest.mark.slow  # ~19 s: in CI's slow stage
@needs_fifo
@pytest.mark.timeout(60)
async def test_a_flight_ticks_fifo_and_ends_as_it_began(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    path = short_mission()
    fleet = fast_fleet(path)
    mission = Mission.from_yaml(path)
    seen: set[tuple[tuple[int, int], tuple[int, int]]] = set()

    def on_tick(flight: Flight) -> None:
        assert flight.watchdog.native_id is not None
        seen.add((_policy(0), _policy(flight.watchdog.native_id)))

    before = _policy(0)
    result = await fly(
        mission, [fleet.url(v.system_id) for v in mission.vehicles], log_dir=tmp_path,
        on_tick=on_tick, realtime_priority=PRIORITY,
    )  # fmt: skip
    assert result.outcome == "arrived", result.detail
    assert seen == {((os.SCHED_FIFO, PRIORITY), (os.SCHED_FIFO, PRIORITY + 1))}
    assert _policy(0) == before
