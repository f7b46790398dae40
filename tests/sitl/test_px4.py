"""Against real PX4 v1.16 SITL: three SIH quadrotors started by the px4-sitl launcher, the
CLI flying ``missions/formation_px4_sitl.yaml`` as a user would.

Run inside the launcher, with nothing else on the instances' ports::

    px4-sitl run 3 -- .venv/bin/python -m pytest -q tests/sitl --sitl px4 \\
        --sitl-root "$(px4-sitl root)"

The tests share the three instances and run in file order: the end-to-end flight first
(every vehicle ends at its home), then the refusal, then the flights cut short (which
leave the vehicles landed where they were).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from apf_mav.mission import Mission
from tests.flight.helpers import read_flight
from tests.sitl.conftest import PX4_GCS_STREAM, PX4_SYSTEM_IDS
from tests.sitl.support import (
    CliFlight,
    Observer,
    assert_landed_at_home,
    assert_refused,
    pid_of,
    resume,
    set_param,
)
from tests.support.paths import MISSIONS

pytestmark = [
    pytest.mark.sitl("px4"),
    pytest.mark.timeout(420),
    pytest.mark.usefixtures("px4_healthy"),
]

MISSION_PATH = MISSIONS / "formation_px4_sitl.yaml"
MISSION = Mission.from_yaml(MISSION_PATH)
SIDS = [v.system_id for v in MISSION.vehicles]
NAMES = {v.system_id: v.id for v in MISSION.vehicles}
assert tuple(sorted(SIDS)) == PX4_SYSTEM_IDS, "the mission flies the launcher's instances"


@pytest.fixture
def observer(sitl: str, px4_healthy: None) -> Iterator[Observer]:
    """A passive listener of PX4's GCS stream, opened once the instances are healthy (that
    check listens on the same port)."""
    watch = Observer([PX4_GCS_STREAM])
    yield watch
    watch.close()


def _all_down(watch: Observer) -> bool:
    return all(s in watch.seen and not watch.seen[s].armed() for s in SIDS)


def test_the_formation_flies_end_to_end(sitl: str, tmp_path: Path) -> None:
    """Exit 0; from the .tlog alone: the formation at the goal, the separation kept, every
    vehicle landed and disarmed at its own home."""
    flight = CliFlight(MISSION_PATH, tmp_path)
    code = flight.finish(timeout=400)
    assert code == 0, flight.out[-3000:] + flight.err[-3000:]
    tlog = flight.tlog()
    assert tlog is not None
    log = read_flight(tlog, MISSION)
    t_arr = log.event_time("arrived")
    pos = np.array([log.position_at(s, t_arr) for s in SIDS])
    leader = MISSION.leader_index
    assert np.linalg.norm(pos[leader] - MISSION.goal_array) <= MISSION.flight.goal_tolerance
    slots = pos[leader] + MISSION.slot_offsets
    for i, v in enumerate(MISSION.vehicles):
        if not v.is_leader:
            assert np.linalg.norm(pos[i] - slots[i]) <= MISSION.flight.slot_tolerance, v.id
    for t in np.linspace(log.event_time("mission"), t_arr, 200):
        p = np.array([log.position_at(s, t) for s in SIDS])
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(SIDS)) * 1e9
        assert d.min() >= MISSION.flight.min_separation
    for v in MISSION.vehicles:
        assert_landed_at_home(log, v)
    # PX4's own words are in the log, under the vehicles' system ids
    texts = {e for _, e in log.vehicle_texts}
    assert any("Disarmed by landing" in t for t in texts), sorted(texts)[:10]


def test_sigint_lands_or_holds_everyone_and_exits_130(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    flight = CliFlight(MISSION_PATH, tmp_path)
    flight.cut_short(signal.SIGINT)
    code = flight.finish(timeout=200)
    assert code == 130, flight.out[-2000:] + flight.err[-2000:]
    # on_abort land: everyone lands (a vehicle above another would hold instead)
    assert observer.wait(lambda: _all_down(observer), 90.0), {
        NAMES[s]: observer.seen[s].heartbeats[-1] for s in observer.seen if s in NAMES
    }


def test_a_killed_controller_leaves_px4s_own_failsafe_in_charge(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    """SIGKILL mid-mission: every vehicle's first mode change comes within link_timeout_s
    + 2 s (COM_OF_LOSS_T, set by preflight), and it lands and disarms — as seen by a passive
    observer of PX4's GCS stream, not by the dead controller's log."""
    flight = CliFlight(MISSION_PATH, tmp_path)
    flight.into_mission()
    assert all(observer.seen[s].armed() for s in SIDS)
    killed = flight.signal(signal.SIGKILL)
    flight.finish(timeout=30)
    limit = MISSION.flight.link_timeout_s + 2.0
    assert observer.wait(
        lambda: all(observer.seen[s].first_mode_change_after(killed) is not None for s in SIDS),
        limit + 1.0,
    )
    for s in SIDS:
        changed = observer.seen[s].first_mode_change_after(killed)
        assert changed is not None and changed - killed <= limit, (NAMES[s], changed, killed)
    assert observer.wait(lambda: _all_down(observer), 90.0)


def test_a_frozen_instance_aborts_the_flight_the_others_land(
    sitl: str, sitl_root: Path, tmp_path: Path, observer: Observer
) -> None:
    """SIGSTOP f1's PX4 mid-mission: the CLI aborts by itself, exit 1 naming f1; the others
    land (on_abort land). f1, resumed, lands by its own offboard-loss failsafe."""
    f1 = next(v for v in MISSION.vehicles if v.id == "f1")
    pid = pid_of(sitl_root, f"px4_{f1.system_id - 1}.pid")
    flight = CliFlight(MISSION_PATH, tmp_path)
    flight.into_mission()
    os.kill(pid, signal.SIGSTOP)
    try:
        code = flight.finish(timeout=200)
        others = [s for s in SIDS if s != f1.system_id]
        assert observer.wait(
            lambda: all(not observer.seen[s].armed() for s in others), 90.0
        ), flight.err
    finally:
        resume(pid)
    assert code == 1, flight.out[-2000:] + flight.err[-2000:]
    assert "f1" in flight.err and "link lost" in flight.err, flight.err
    assert observer.wait(lambda: _all_down(observer), 90.0)


def test_an_arming_refusal_names_the_vehicle_and_px4s_reason(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    """COM_ARMABLE=0 on f2's instance (a check PX4 makes before arming): one line naming f2
    and PX4's own reason; nobody is left armed or in the air. (The mission's ready timeout
    is shortened to 20 s: f2 never reports itself armable.) Last in the file: the parameter
    change is the one thing these tests do to an instance that a later flight could feel."""
    f2 = next(v for v in MISSION.vehicles if v.id == "f2")
    url = f"udpin:127.0.0.1:{14540 + f2.system_id - 1}"
    mission = tmp_path / "short_ready.yaml"
    mission.write_text(
        MISSION_PATH.read_text().replace("ready_timeout_s: 60", "ready_timeout_s: 20")
    )
    set_param(url, f2.system_id, "COM_ARMABLE", 0, px4_int=True)
    try:
        flight = CliFlight(mission, tmp_path)
        code = flight.finish(timeout=200)
    finally:
        set_param(url, f2.system_id, "COM_ARMABLE", 1, px4_int=True)
    assert_refused(flight, code, "f2", "PX4", "Preflight Fail: Vehicle is in safety configuration")
    assert observer.wait(lambda: _all_down(observer), 30.0), observer.seen
