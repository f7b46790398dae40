"""End to end: fly the mock with ``apf_mav.flight``, replay the flight's own .tlog, and get
the flight's own figures back.

The flight measures at its 20 Hz ticks, the replay on every recorded sample (the same
position reports) and, for fleet quantities, on an interpolated grid; hence the tolerances:
clearance 0.05 m, separation and formation error 0.1 m, path length 0.05 m + 0.1 % (and
never shorter than the flight's, which cuts corners between ticks). The re-planner must
reproduce the mission phase's setpoints to float32 precision (1e-3 m/s), except within
2 cm of a vehicle's target, where the sample it saw is ambiguous
(:data:`tests.support.replan.NEAR_DIFF`, 0.04 m/s).

The shipped 6-vehicle ``missions/formation.yaml`` takes minutes to fly: it is marked
``slow`` (run with ``pytest --slow``); a 2-vehicle, 20 m mission past one obstacle (≈ 18 s)
always runs.
"""

from __future__ import annotations

import asyncio
import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import summarise
from apf_mav.mission import Mission
from sitl_mock.testing import MockFleetProcess
from tests.support.paths import MISSIONS
from tests.support.replan import assert_replanned

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("apf_mav.flight") is None,
    reason="apf_mav.flight (apf-mav fly) is not installed yet",
)


PAIR: dict[str, Any] = {
    "version": 1,
    "name": "pair",
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
    "ground": 0.0,
    "goal": [20, 0, 8],
    "vehicles": [
        {
            "id": "leader",
            "role": "leader",
            "start": [0, 0, 8],
            "home": [0, 0],
            "system_id": 1,
            "connection": "mock",
        },
        {
            "id": "f1",
            "role": "follower",
            "start": [-3, 3, 8],
            "home": [-3, 3],
            "slot": {"offset": [-3, 3, 0]},
            "system_id": 2,
            "connection": "mock",
        },
    ],
    "obstacles": [{"type": "cylinder", "center": [10, -2.5], "radius": 1.5, "height": 30}],
    "flight": {"on_arrival": "land", "on_abort": "land"},
}


def _fly(mission_path: Path, log_dir: Path) -> Any:
    from apf_mav.flight import fly

    mission = Mission.from_yaml(mission_path)
    with MockFleetProcess.start(mission=mission_path, fast=True) as mock:
        return asyncio.run(fly(mission, mock.urls, log_dir=log_dir))


def _check(mission_path: Path, tmp_path: Path) -> None:
    mission = Mission.from_yaml(mission_path)
    result = _fly(mission_path, tmp_path / "logs")
    assert result.tlog is not None and result.tlog.exists()
    o = mission.origin
    assert o is not None
    log = read_log(result.tlog, origin=(o.lat, o.lon, o.alt))
    assert log.skipped == 0
    s = summarise(log, mission)
    assert result.outcome == "arrived"
    assert s.outcome == "reached", s.detail
    assert s.reported is not None and s.reported.startswith("arrived")
    clearance = min(min(v.clearance.values()) for v in s.vehicles)
    assert clearance == pytest.approx(result.min_clearance, abs=0.05)
    separation = min(min(v.separation.values()) for v in s.vehicles)
    assert separation == pytest.approx(result.min_separation, abs=0.1)
    worst = max(v.formation_error[2] for v in s.vehicles if v.formation_error is not None)
    assert worst == pytest.approx(result.max_formation_error, abs=0.1)
    # to the slots flown: the planner's own record of each tick, as the flight pooled it
    flown = [v.flown_slot_error for v in s.vehicles if v.flown_slot_error is not None]
    assert flown and result.formation_stats is not None
    assert max(f[2] for f in flown) == pytest.approx(result.formation_stats[2], abs=0.1)
    # The flight adds up the positions it saw at its ticks; a report that came and went
    # between two ticks is a corner it cuts: its path is a chord of the replay's.
    paths = np.array([v.path_length for v in s.vehicles])
    assert (paths >= result.path_lengths - 0.05).all(), (paths, result.path_lengths)
    np.testing.assert_allclose(paths, result.path_lengths, rtol=1e-3, atol=0.05)
    assert_replanned(log, mission, far=1e-3, ticks=50)



def test_fly_pair_then_replay(tmp_path: Path) -> None:
    path = tmp_path / "pair.yaml"
    path.write_text(yaml.safe_dump(PAIR))
    _check(path, tmp_path)


@pytest.mark.slow
def test_fly_formation_then_replay(tmp_path: Path) -> None:
    _check(MISSIONS / "formation.yaml", tmp_path)
