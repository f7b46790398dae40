"""Vehicles standing on very different home points (each its own local NED origin) still
fly in formation: positions come from the global position in the mission's frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from apf_mav.flight import fly
from apf_mav.mission import Mission
from tests.flight.helpers import FleetFactory, MissionFactory


@pytest.mark.timeout(90)
async def test_different_homes_fly_in_formation(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    vehicles = [
        {"id": "leader", "role": "leader", "start": [0, 0, 5], "home": [3, -4],
         "system_id": 1, "connection": "mock"},
        {"id": "f1", "role": "follower", "start": [-3, 0, 6], "home": [-6, 4],
         "slot": {"offset": [-3, 0, 1]}, "system_id": 2, "connection": "mock"},
        {"id": "f2", "role": "follower", "start": [0, -3, 4], "home": [8, -8],
         "slot": {"offset": [0, -3, -1]}, "system_id": 3, "connection": "mock"},
    ]  # fmt: skip
    path = short_mission(name="homes", vehicles=vehicles, on_arrival="hold")
    mission = Mission.from_yaml(path)
    fleet = fast_fleet(path)
    homes = {fleet.state(s).home for s in (1, 2, 3)}
    assert len(homes) == 3, "three local NED origins"
    result = await fly(mission, [fleet.url(s) for s in (1, 2, 3)], log_dir=tmp_path)
    assert result.outcome == "arrived", result.detail
    # the truth, from the mock's world frame (not the controller's conversion)
    truth = np.array([fleet.state(s).world_enu for s in (1, 2, 3)])
    local = np.array([fleet.state(s).position_ned for s in (1, 2, 3)])
    assert np.linalg.norm(truth[0] - mission.goal_array) <= mission.flight.goal_tolerance + 0.1
    slots = truth[0] + mission.slot_offsets
    err = np.linalg.norm(truth - slots, axis=1)
    assert np.all(err[1:] <= mission.flight.slot_tolerance), err
    # in their own local frames the three are nowhere near a formation: the frames differ
    local_enu = local[:, [1, 0, 2]] * np.array([1, 1, -1])
    local_err = np.linalg.norm(local_enu - (local_enu[0] + mission.slot_offsets), axis=1)
    assert np.all(local_err[1:] > 5.0), local_err
    for s in (1, 2, 3):
        st = fleet.state(s)
        assert st.in_air and st.mode.name == "HOLD"  # on_arrival: hold
