"""Against real PX4 SITL (skipped without ``--sitl URL``): the three-instance mission of the
README's recipe, started as ``pytest tests/flight --sitl udpin://127.0.0.1:14540
--sitl udpin://127.0.0.1:14541 --sitl udpin://127.0.0.1:14542``."""

from __future__ import annotations

from pathlib import Path

import pytest

from apf_mav.flight import FlightLimits, fly
from apf_mav.mission import Mission
from tests.support.paths import ROOT

SITL_MISSION = ROOT / "missions" / "formation_px4_sitl.yaml"


@pytest.mark.sitl
@pytest.mark.timeout(600)
async def test_px4_sitl_formation(pytestconfig: pytest.Config, tmp_path: Path) -> None:
    urls: list[str] = pytestconfig.getoption("--sitl")
    mission = Mission.from_yaml(SITL_MISSION)
    if len(urls) != len(mission.vehicles):
        pytest.skip(f"{SITL_MISSION.name} needs {len(mission.vehicles)} --sitl URLs")
    result = await fly(
        mission, urls, log_dir=tmp_path, limits=FlightLimits(ready=120.0), connect_timeout=60.0
    )
    assert result.outcome == "arrived", result.detail
    assert result.arrival_errors is not None
    assert result.arrival_errors[mission.leader_index] <= mission.flight.goal_tolerance
    assert all(not armed and not in_air for _, armed, in_air in result.final_states)
