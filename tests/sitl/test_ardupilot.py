"""Against real ArduCopter 4.6 SITL: three copters started by the ardupilot-sitl launcher,
the CLI flying ``missions/formation_ardupilot_sitl.yaml`` through the same layer as PX4.

Run inside the launcher::

    ardupilot-sitl run 3 -- .venv/bin/python -m pytest -q tests/sitl --sitl ardupilot \\
        --sitl-root "$(ardupilot-sitl root)"

The first flight waits for ArduCopter's estimator (~45 s after boot). The tests share the
three instances and run in file order: the end-to-end flight first, the same mission flown
by one ``apf-mav fly --vehicle`` process per copter, then the flights cut short (Ctrl-C,
the controller killed, an instance frozen), which leave the vehicles landed where they were.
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
from tests.sitl.support import (
    CliFlight,
    Observer,
    assert_landed_at_home,
    assert_refused,
    fly_onboard,
    pid_of,
    resume,
    set_param,
)
from tests.support.paths import MISSIONS

pytestmark = [pytest.mark.sitl("ardupilot"), pytest.mark.timeout(480)]

MISSION_PATH = MISSIONS / "formation_ardupilot_sitl.yaml"
MISSION = Mission.from_yaml(MISSION_PATH)
SIDS = [v.system_id for v in MISSION.vehicles]
NAMES = {v.system_id: v.id for v in MISSION.vehicles}
#: ArduCopter's custom_mode numbers seen here.
LAND, BRAKE, GUIDED = 9, 17, 4


def _tcp(system_id: int) -> str:
    """The instance's second TCP MAVLink port: it streams heartbeats with nothing asked."""
    return f"tcp:127.0.0.1:{5763 + 10 * (system_id - 1)}"


@pytest.fixture
def observer(sitl: str) -> Iterator[Observer]:
    watch = Observer([_tcp(s) for s in SIDS])
    yield watch
    watch.close()


def _all_down(watch: Observer) -> bool:
    return all(s in watch.seen and not watch.seen[s].armed() for s in SIDS)


def test_the_formation_flies_end_to_end(sitl: str, tmp_path: Path) -> None:
    """Exit 0; from the .tlog alone: the formation at the goal, the separation and the
    clearance kept, every vehicle landed and disarmed at its own home."""
    flight = CliFlight(MISSION_PATH, tmp_path)
    code = flight.finish(timeout=460)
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
    for t in np.linspace(log.event_time("forming up"), t_arr, 300):
        p = np.array([log.position_at(s, t) for s in SIDS])
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(SIDS)) * 1e9
        assert d.min() >= MISSION.flight.min_separation
    for v in MISSION.vehicles:
        assert_landed_at_home(log, v)
    texts = {e for _, e in log.vehicle_texts}
    assert any("Disarming motors" in t for t in texts), sorted(texts)[:10]


def test_three_companion_processes_fly_the_formation(sitl: str, tmp_path: Path) -> None:
    """As on PX4 (tests/sitl/test_px4_onboard.py): each copter's own companion, its own
    link only, the peers over loopback UDP."""
    fly_onboard(MISSION_PATH, MISSION, tmp_path)


def test_sigint_lands_everyone_and_exits_130(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    """Ctrl-C mid-mission: exit 130, and (on_abort land, no vehicle above another) every
    copter lands and disarms, as a passive observer of ArduPilot's own ports sees it."""
    flight = CliFlight(MISSION_PATH, tmp_path)
    stopped = flight.cut_short(signal.SIGINT)
    code = flight.finish(timeout=200)
    assert code == 130, flight.out[-2000:] + flight.err[-2000:]
    assert observer.wait(lambda: _all_down(observer), 120.0), {
        NAMES[s]: observer.seen[s].heartbeats[-1] for s in observer.seen if s in NAMES
    }
    for s in SIDS:
        modes = [c for t, _, c in observer.seen[s].heartbeats if t >= stopped]
        assert LAND in modes, (NAMES[s], sorted(set(modes)))


def test_a_killed_controller_leaves_the_gcs_failsafe_in_charge(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    """SIGKILL mid-mission: GUID_TIMEOUT stops the vehicles, then ArduCopter's GCS failsafe
    (the controller is their GCS, SYSID_MYGCS) lands them: each one's first mode change
    comes within FS_GCS_TIMEOUT + 1 s, to LAND, and it disarms — as seen by a passive
    observer on ArduPilot's own TCP ports, not by the dead controller's log."""
    flight = CliFlight(MISSION_PATH, tmp_path)
    flight.into_mission()
    assert all(observer.seen[s].armed() for s in SIDS)
    killed = flight.signal(signal.SIGKILL)
    flight.finish(timeout=30)
    limit = max(MISSION.flight.link_timeout_s, 2.0) + 1.0
    assert observer.wait(
        lambda: all(observer.seen[s].first_mode_change_after(killed) is not None for s in SIDS),
        limit + 2.0,
    )
    for s in SIDS:
        seen = observer.seen[s]
        changed = seen.first_mode_change_after(killed)
        assert changed is not None, NAMES[s]
        assert changed - killed <= limit, (NAMES[s], changed - killed)
        after = [c for t, _, c in seen.heartbeats if t >= changed]
        assert after and after[0] == LAND, (NAMES[s], after[:3])
    assert observer.wait(lambda: _all_down(observer), 120.0)


def test_a_frozen_instance_aborts_the_flight_the_others_land(
    sitl: str, sitl_root: Path, tmp_path: Path, observer: Observer
) -> None:
    """SIGSTOP f1's ArduCopter mid-mission: the CLI aborts by itself, exit 1 naming f1; the
    others land (on_abort land). Resumed, f1 finds its GCS gone and lands by itself."""
    f1 = next(v for v in MISSION.vehicles if v.id == "f1")
    pid = pid_of(sitl_root, f"ap_{f1.system_id - 1}.pid")
    flight = CliFlight(MISSION_PATH, tmp_path)
    flight.into_mission()
    os.kill(pid, signal.SIGSTOP)
    try:
        code = flight.finish(timeout=200)
        others = [s for s in SIDS if s != f1.system_id]
        assert observer.wait(
            lambda: all(not observer.seen[s].armed() for s in others), 120.0
        ), flight.err
    finally:
        resume(pid)
    assert code == 1, flight.out[-2000:] + flight.err[-2000:]
    assert "f1" in flight.err and "link lost" in flight.err, flight.err
    assert observer.wait(lambda: _all_down(observer), 120.0)


def _set_param(system_id: int, name: str, value: float) -> None:
    """Set one ArduPilot parameter on the instance's first TCP port (the flight holds UDP)."""
    url = f"tcp:127.0.0.1:{5762 + 10 * (system_id - 1)}"
    set_param(url, system_id, name, value, source_system=254)


def test_an_arming_refusal_names_the_vehicle_and_ardupilots_reason(
    sitl: str, tmp_path: Path, observer: Observer
) -> None:
    """BATT_ARM_VOLT above SITL's 12.6 V pack on f2's instance (a check ArduCopter makes
    before arming): one line naming f2 and ArduPilot's own reason; nobody is left armed or
    in the air. (The mission's ready timeout is cut to 45 s: ArduCopter repeats its PreArm
    reasons every 30 s.) Last in the file: the parameter change is the one thing these
    tests do to an instance that a later flight could feel."""
    f2 = next(v for v in MISSION.vehicles if v.id == "f2")
    mission = tmp_path / "short_ready.yaml"
    mission.write_text(
        MISSION_PATH.read_text().replace("ready_timeout_s: 120", "ready_timeout_s: 45")
    )
    _set_param(f2.system_id, "BATT_ARM_VOLT", 20.0)
    try:
        flight = CliFlight(mission, tmp_path)
        code = flight.finish(timeout=200)
    finally:
        _set_param(f2.system_id, "BATT_ARM_VOLT", 0.0)
    assert_refused(flight, code, "f2", "ArduPilot", "below minimum arming voltage")
    assert observer.wait(lambda: _all_down(observer), 30.0), observer.seen
