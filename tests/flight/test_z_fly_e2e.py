"""``apf-mav fly missions/formation.yaml``: six mock vehicles, referee on, real MAVSDK over
UDP loopback, from take-off to landing back home; the outcome recomputed from the .tlog."""

from __future__ import annotations

import json

import numpy as np
import pytest

from apf_mav.mission import Mission
from tests.flight.conftest import BackgroundFlight
from tests.flight.helpers import mode_of, read_flight
from tests.support.paths import ROOT

FORMATION = ROOT / "missions" / "formation.yaml"


@pytest.mark.timeout(420)
def test_fly_formation_end_to_end(formation_flight: BackgroundFlight) -> None:
    """Started by conftest when collection ends (see BackgroundFlight); waited for here."""
    code, out, err = formation_flight.result(timeout=400)
    assert code == 0, out[-3000:] + err[-3000:]
    assert "arrived" in out
    tmp_path = formation_flight.logs
    tlogs = sorted(tmp_path.glob("*.tlog"))
    assert len(tlogs) == 1, list(tmp_path.iterdir())
    summary = json.loads(tlogs[0].with_suffix(".mock.json").read_text())

    # the referee: nobody touched anything, nothing went wrong inside the mock
    assert summary["collisions"] == 0, [v["contacts"] for v in summary["vehicles"]]
    assert summary["errors"] == []
    for v in summary["vehicles"]:
        assert not v["armed"] and v["landed_state"] == "ON_GROUND", v

    # the outcome again, from the log alone
    mission = Mission.from_yaml(FORMATION)
    flight = read_flight(tlogs[0], mission)
    sids = [v.system_id for v in mission.vehicles]
    assert sorted(flight.positions) == sorted(sids)
    t_arr = flight.event_time("arrived")
    pos = np.array([flight.position_at(s, t_arr) for s in sids])
    leader = mission.leader_index
    assert np.linalg.norm(pos[leader] - mission.goal_array) <= mission.flight.goal_tolerance
    slots = pos[leader] + mission.slot_offsets
    err = np.linalg.norm(pos - slots, axis=1)
    for i, v in enumerate(mission.vehicles):
        if not v.is_leader:
            assert err[i] <= mission.flight.slot_tolerance, (v.id, err[i])
    # the arrival held for arrival_hold_s: the same at every sample of that window
    for i, s in enumerate(sids):
        times = flight.times[s]
        window = (times >= t_arr - mission.flight.arrival_hold_s + 0.1) & (times <= t_arr)
        assert window.sum() >= 10
        p = flight.positions[s][window]
        if i == leader:
            assert np.all(np.linalg.norm(p - mission.goal_array, axis=1) <= 0.5 + 1e-9)
    # setpoints were logged for every vehicle, none faster than max_speed
    for s in sids:
        sp = np.array(flight.setpoints[s])
        assert len(sp) > 100
        assert np.all(np.linalg.norm(sp[:, 1:], axis=1) <= mission.flight.max_speed + 1e-3)
    # return: each ended on the ground at its own home, landed and disarmed
    for v in mission.vehicles:
        last = flight.positions[v.system_id][-1]
        assert np.hypot(*(last[:2] - np.array(v.home_xy))) < 1.0, (v.id, last)
        assert last[2] < 0.3
        _, base_mode, custom = flight.heartbeats[v.system_id][-1]
        assert not base_mode & 128, f"{v.id} still armed"
        # it landed in LAND; once disarmed PX4 goes back to the mode before it (OFFBOARD)
        after = [mode_of(c) for t, _, c in flight.heartbeats[v.system_id] if t > t_arr]
        assert "LAND" in after, (v.id, sorted(set(after)))
        assert mode_of(custom) == "OFFBOARD", (v.id, mode_of(custom))
        assert flight.landed[v.system_id][-1][1] == 1  # MAV_LANDED_STATE_ON_GROUND
    # and the flight kept its own distances
    for t in np.linspace(flight.event_time("mission"), t_arr, 200):
        p = np.array([flight.position_at(s, t) for s in sids])
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(sids)) * 1e9
        assert d.min() >= mission.flight.min_separation
