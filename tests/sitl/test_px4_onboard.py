"""Against real PX4 v1.16 SITL: one ``apf-mav fly --vehicle`` process per PX4 instance,
each with its own MAVSDK connection to its own instance only, the peers over loopback UDP.

Run inside the launcher (after or instead of ``test_px4.py``, never beside it)::

    px4-sitl run 3 -- .venv/bin/python -m pytest -q tests/sitl/test_px4_onboard.py \\
        --sitl px4 --sitl-root "$(px4-sitl root)"
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.flight.helpers import TlogFlight, read_flight
from tests.sitl.support import CliFlight, assert_landed_at_home
from tests.sitl.test_px4 import MISSION, MISSION_PATH

pytestmark = [pytest.mark.sitl("px4"), pytest.mark.timeout(480)]

#: Where each companion's peer bus listens (loopback, clear of PX4's 14540-14580, 18570+).
BUS = {v.id: 14601 + k for k, v in enumerate(MISSION.vehicles)}


def test_three_companion_processes_fly_the_formation(sitl: str, tmp_path: Path) -> None:
    """Every process exits 0; from each one's .tlog (its own PX4's telemetry): the
    formation at the goal at the leader's arrival, each vehicle landed at its own home."""
    flights: dict[str, CliFlight] = {}
    for v in MISSION.vehicles:
        peers = [f"udpout://127.0.0.1:{BUS[w.id]}" for w in MISSION.vehicles if w.id != v.id]
        folder = tmp_path / v.id
        folder.mkdir()
        flights[v.id] = CliFlight(
            MISSION_PATH, folder, "--vehicle", v.id, "--bus", f"udpin://127.0.0.1:{BUS[v.id]}",
            "--peers", *peers,
        )  # fmt: skip
    codes = {name: f.finish(timeout=450) for name, f in flights.items()}
    report = "\n".join(f"--- {n}\n{f.out[-2000:]}{f.err[-1000:]}" for n, f in flights.items())
    assert set(codes.values()) == {0}, report
    logs: dict[str, TlogFlight] = {}
    for v in MISSION.vehicles:
        tlog = flights[v.id].tlog()
        assert tlog is not None
        logs[v.id] = read_flight(tlog, MISSION)
    leader = MISSION.vehicles[MISSION.leader_index]
    t_arr = logs[leader.id].event_time("arrived")
    pos = np.array([logs[v.id].position_at(v.system_id, t_arr) for v in MISSION.vehicles])
    lead = pos[MISSION.leader_index]
    assert np.linalg.norm(lead - MISSION.goal_array) <= MISSION.flight.goal_tolerance
    for i, v in enumerate(MISSION.vehicles):
        if not v.is_leader:
            err = np.linalg.norm(pos[i] - (lead + MISSION.slot_offsets[i]))
            assert err <= MISSION.flight.slot_tolerance, (v.id, err)
        assert_landed_at_home(logs[v.id], v)
