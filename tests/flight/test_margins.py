"""The barriers hold their margins on a busy machine with a slow airframe.

A loaded laptop makes control ticks late (the setpoint before flown longer) and a real
airframe follows its setpoints with a lag: the flight must still keep ``min_separation``
between vehicles and ``vehicle_radius`` off obstacles, and arrive. Both are injected
deterministically: the airframe through the mock (PX4's lag model at the slow end of what
was measured: 0.1 s dead time, τ 0.75 s, 2.5 m/s²), the late ticks by blocking the flight's
event loop on a fixed schedule, as a CPU hog does.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import pytest

from apf_mav.control.barrier import (
    JOINT_MARGIN,
    OBSTACLE_MARGIN,
    SEPARATION_MARGIN,
    TICK_LATENESS_S,
)
from apf_mav.flight import Flight, fly
from apf_mav.flight.result import TICK_STAGES
from apf_mav.logs import read_log
from apf_mav.logs.events import BARRIER, mission_window
from apf_mav.logs.tlog import LAG_DIAGNOSTIC, LATE_TICK_DIAGNOSTIC
from apf_mav.mission import Mission
from sitl_mock.dynamics import AirframeParams
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig
from tests.flight.helpers import FleetFactory, MissionFactory
from tests.support.replan import assert_replanned

#: PX4's response as the barrier models it (apf_mav.mavlink.px4.PX4_LAG), on the mock.
SLOW_AIRFRAME = AirframeParams(
    tau=0.75, tau_z=0.2, dead_time=0.1, max_accel=2.5, max_climb=6.0, max_descent=6.0
)
#: Three PX4 SIH instances on CI's two loaded cores, as fitted to a flight's log: slower
#: than the barrier's model of PX4 (0.2 s + τ 1.15 s against 0.1 s + 0.75 s).
LOADED_AIRFRAME = replace(SLOW_AIRFRAME, tau=1.15, dead_time=0.2)
#: Each vehicle's home 15 m behind its start: the form-up flies there (the fit's evidence).
HOMES_BACK = {"leader": [-15.0, 0.0], "f1": [-18.0, 2.5], "f2": [-18.0, -2.5]}
#: Every LATE_EVERY-th tick of the mission blocks the loop this long (s).
LATE_EVERY = 4
LATE_S = TICK_LATENESS_S - 0.05

#: The followers start on each other's side of the leader: to reach their slots they cross
#: (the separation barrier), while the leader passes a cylinder close to its line (the
#: obstacle barrier).
CROSSING = [
    {"id": "leader", "role": "leader", "start": [0, 0, 4], "home": [0, 0],
     "system_id": 1, "connection": "mock"},
    {"id": "f1", "role": "follower", "start": [-3, 2.5, 4], "home": [-3, 2.5],
     "slot": {"offset": [-3, -2.5, 0]}, "system_id": 2, "connection": "mock"},
    {"id": "f2", "role": "follower", "start": [-3, -2.5, 4], "home": [-3, -2.5],
     "slot": {"offset": [-3, 2.5, 0]}, "system_id": 3, "connection": "mock"},
]  # fmt: skip


def _crossing(
    short_mission: MissionFactory, fast_fleet: FleetFactory, name: str,
    airframe: AirframeParams, vehicles: list[dict[str, object]],
) -> tuple[Mission, MockFleet]:  # fmt: skip
    """The crossing mission past the cylinder near the leader's line, and its mock fleet
    flying ``airframe``."""
    path = short_mission(
        name,
        vehicles=vehicles,
        goal=[16.0, 0.0, 5.0],
        obstacles=[{"type": "cylinder", "center": [8.0, 0.6], "radius": 1.0, "height": 20.0}],
    )
    fleet = fast_fleet(path, config=replace(VehicleConfig.fast(), airframe=airframe))
    return Mission.from_yaml(path), fleet


@pytest.mark.slow  # 30-40 s: in CI's slow stage
@pytest.mark.timeout(120)
async def test_late_ticks_and_a_slow_airframe_keep_the_margins(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    mission, fleet = _crossing(short_mission, fast_fleet, "margins", SLOW_AIRFRAME, CROSSING)
    ticks = {"mission": 0, "late": 0}

    def busy(flight: Flight) -> None:
        if flight.phase != "mission":
            return
        ticks["mission"] += 1
        if ticks["mission"] % LATE_EVERY == 0:
            ticks["late"] += 1
            time.sleep(LATE_S)  # the event loop blocked, as under a CPU hog

    urls = [fleet.url(v.system_id) for v in mission.vehicles]
    result = await fly(mission, urls, log_dir=tmp_path / "logs", on_tick=busy)
    assert result.outcome == "arrived", result.detail
    assert ticks["late"] > 50, ticks  # the schedule really ran
    print(f"least separation {result.min_separation:.2f} m, clearance {result.min_clearance:.2f} m")
    # the flight's own measurements (telemetry) ...
    assert result.min_separation >= mission.flight.min_separation, result.min_separation
    assert result.min_clearance >= mission.planner.vehicle_radius, result.min_clearance
    # ... and the mock's truth: nobody touched an obstacle, nobody came too close
    assert fleet.contacts == []
    # the log says how late each tick was, as the barrier's model was told ...
    assert result.tlog is not None
    o = mission.origin
    assert o is not None
    log = read_log(result.tlog, origin=(o.lat, o.lon, o.alt))
    late = log.diagnostics[LATE_TICK_DIAGNOSTIC]
    recorded = int((late.values >= LATE_S - 0.1).sum())
    assert recorded >= 0.9 * ticks["late"], (recorded, ticks)
    # ... and replay --replan reproduces every tick, the late ones included
    assert_replanned(log, mission, far=1e-3, ticks=100)


@pytest.mark.slow  # 30-40 s: in CI's slow stage
@pytest.mark.timeout(120)
async def test_an_airframe_slower_than_its_model_is_fitted_and_keeps_the_margins(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    """Real PX4 SITL on a loaded CI machine followed with τ 0.9-1.15 s where the barrier
    planned 0.75 s, and two followers closed to 1.95 m against the 2 m minimum. The flight
    fits each vehicle's lag to its velocity and plans with it: fitted during the 15 m
    form-up, the crossing followers keep the whole keep-out of a pair held jointly,
    min_separation + SEPARATION_MARGIN + JOINT_MARGIN (2.1 m; planned as PX4 they came to
    2.02 m, fitted 2.37 m), the log records each fit, and replay --replan, applying the
    logged fits, gives back every setpoint."""
    back = [dict(v, home=HOMES_BACK[str(v["id"])]) for v in CROSSING]
    mission, fleet = _crossing(short_mission, fast_fleet, "loaded", LOADED_AIRFRAME, back)
    urls = [fleet.url(v.system_id) for v in mission.vehicles]
    result = await fly(mission, urls, log_dir=tmp_path / "logs")
    assert result.outcome == "arrived", result.detail
    print(f"least separation {result.min_separation:.2f} m, clearance {result.min_clearance:.2f} m")
    keep = mission.flight.min_separation + SEPARATION_MARGIN + JOINT_MARGIN
    assert result.min_separation >= keep, result.min_separation
    assert result.min_clearance >= mission.planner.vehicle_radius + OBSTACLE_MARGIN
    assert fleet.contacts == []
    assert result.tlog is not None
    o = mission.origin
    assert o is not None
    log = read_log(result.tlog, origin=(o.lat, o.lon, o.alt))
    window = mission_window(log)
    assert window is not None
    for v in mission.vehicles:  # each fitted slower than its model in the form-up, logged
        assert any(f"{BARRIER} {v.id} follows" in e for e in result.events), result.events
        fits = log.vehicles[v.system_id].diagnostics[LAG_DIAGNOSTIC]
        assert fits.values[fits.t < window[0]].max(initial=1.0) >= 1.25, (v.id, fits)
    assert_replanned(log, mission, far=1e-3, ticks=100)


@pytest.mark.slow  # 30-40 s: in CI's slow stage
@pytest.mark.timeout(120)
async def test_the_return_lands_a_slow_airframe_at_its_home(
    short_mission: MissionFactory, fast_fleet: FleetFactory, tmp_path: Path
) -> None:
    """PX4 v1.16 SITL's leader reached 0.4 m above its home still flying 2.1 m/s; LAND
    brakes to its stopping point and it touched down 1.57 m away. The return waits for each
    vehicle to settle over its home before landing it."""
    path = short_mission("return", vehicles=CROSSING, goal=[16.0, 0.0, 5.0], on_arrival="return")
    mission = Mission.from_yaml(path)
    fleet = fast_fleet(path, config=replace(VehicleConfig.fast(), airframe=SLOW_AIRFRAME))
    urls = [fleet.url(v.system_id) for v in mission.vehicles]
    result = await fly(mission, urls, log_dir=tmp_path / "logs")
    assert result.outcome == "arrived", result.detail
    # where the ticks' time went: every stage timed, none of them longer than the ticks
    assert list(result.stage_s) == list(TICK_STAGES)
    assert all(0 < s < result.duration_s for s in result.stage_s.values()), result.stage_s
    assert 0 < result.telemetry_s < result.duration_s
    for v in mission.vehicles:
        s = fleet.state(v.system_id)
        off = math.hypot(s.world_enu[0] - v.home_xy[0], s.world_enu[1] - v.home_xy[1])
        assert off <= 0.75, (v.id, off)  # LAND_TOLERANCE (0.25 m), a brake from 0.5 m/s
        assert not s.armed
