"""Frames at the edge and the autopilots' modes and failsafe parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_mav.mavlink import ARDUPILOT, PX4, Autopilot, Param, autopilot_for, enu_to_ned, ned_to_enu
from apf_mav.mavlink.autopilot import VehicleView
from apf_mav.mission import FlightConfig


@pytest.mark.timeout(10)
def test_enu_ned_both_ways() -> None:
    assert enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)  # east 1, north 2, up 3
    assert ned_to_enu((2.0, 1.0, -3.0)) == (1.0, 2.0, 3.0)
    rng = np.random.default_rng(1234)
    for v in rng.normal(size=(20, 3)):
        assert ned_to_enu(enu_to_ned(v)) == pytest.approx(tuple(v))
        assert enu_to_ned(ned_to_enu(v)) == pytest.approx(tuple(v))


@pytest.mark.timeout(10)
def test_autopilot_from_heartbeat_and_its_modes() -> None:
    assert autopilot_for(12) is PX4 and autopilot_for(3) is ARDUPILOT and autopilot_for(0) is PX4
    assert PX4.mode_name(6 << 16) == "OFFBOARD"
    assert PX4.mode_name((4 << 16) | (3 << 24)) == "HOLD"
    assert PX4.mode_name((4 << 16) | (6 << 24)) == "LAND"
    assert ARDUPILOT.mode_name(4) == "GUIDED"
    assert ARDUPILOT.mode_name(17) == "BRAKE"
    assert PX4.hold_mode == "HOLD" and ARDUPILOT.hold_mode == "BRAKE"


def _params(ap: Autopilot, flight: FlightConfig) -> dict[str, Param]:
    return {p.name: p for p in ap.failsafe_params(flight, (0.0, 0.0), 0.0, 245)}


@pytest.mark.timeout(10)
def test_px4_failsafes_need_no_ground_station() -> None:
    """Offboard loss lands or holds; NAV_DLL_ACT, which makes arming need a GCS, is never
    set; the fence cylinder holds the mission's box."""
    hold = _params(PX4, FlightConfig(on_abort="hold", link_timeout_s=1.5))
    assert hold["COM_OBL_RC_ACT"].value == 5 and hold["COM_OF_LOSS_T"].value == 1.5
    land = _params(PX4, FlightConfig())
    assert land["COM_OBL_RC_ACT"].value == 4 and land["GF_ACTION"].value == 5
    assert "NAV_DLL_ACT" not in land and "NAV_DLL_ACT" not in hold
    assert land["GF_MAX_HOR_DIST"].value >= math.hypot(120, 120)
    assert PX4.takeoff_params(8.0) == [Param("MIS_TAKEOFF_ALT", 8.0, False)]


@pytest.mark.timeout(10)
def test_arducopter_makes_the_controller_its_ground_station() -> None:
    land = _params(ARDUPILOT, FlightConfig(link_timeout_s=1.0))
    assert land["SYSID_MYGCS"].value == 245 and land["SYSID_MYGCS"].is_int
    assert land["FS_GCS_ENABLE"].value == 5  # land
    assert land["FS_GCS_TIMEOUT"].value == 2.0  # never under MAVSDK's 1 Hz heartbeat × 2
    assert land["GUID_TIMEOUT"].value == 1.0
    assert land["FS_OPTIONS"].mask == 4 and land["FS_OPTIONS"].value == 0  # bit 2 cleared
    hold = _params(ARDUPILOT, FlightConfig(on_abort="hold", link_timeout_s=3.0))
    assert hold["FS_GCS_ENABLE"].value == 7 and hold["FS_GCS_TIMEOUT"].value == 3.0
    assert ARDUPILOT.takeoff_params(8.0) == []


@pytest.mark.timeout(10)
def test_what_a_vehicle_is_doing() -> None:
    # PX4 shows OFFBOARD again once landed and disarmed: it is landed, not flying
    assert PX4.doing(VehicleView("OFFBOARD", False, 1, 3), in_air=False) == "landed, disarmed"
    assert PX4.doing(VehicleView("HOLD", True, 2, 4), in_air=True) == "holding"
    assert ARDUPILOT.doing(VehicleView("BRAKE", True, 2, 4), in_air=True) == "holding"
    assert PX4.doing(VehicleView("LAND", True, 4, 4), in_air=True) == "landing"
    # GUIDED is not "missing" here: the link switches to arm_in_mode itself, once booted
    # (a mode set before STANDBY is overwritten by INITIAL_MODE)
    assert ARDUPILOT.arm_in_mode is not None
    assert ARDUPILOT.mode_name(ARDUPILOT.arm_in_mode) == ARDUPILOT.commanded_mode == "GUIDED"
    assert ARDUPILOT.not_ready(VehicleView("STABILIZE", False, 1, 3)) == []
    assert ARDUPILOT.not_ready(VehicleView("GUIDED", False, 1, 1)) == ["standby (booting)"]
    assert PX4.not_ready(VehicleView("HOLD", False, 1, 1)) == []
