"""Frames at the edge and the autopilots' modes and failsafe parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_mav.mavlink import ARDUPILOT, PX4, autopilot_for, enu_to_ned, ned_to_enu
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
def test_autopilot_quirks_from_heartbeat() -> None:
    assert autopilot_for(12) is PX4 and autopilot_for(3) is ARDUPILOT and autopilot_for(0) is PX4
    assert PX4.mode_name(6 << 16) == "OFFBOARD"
    assert PX4.mode_name((4 << 16) | (3 << 24)) == "HOLD"
    assert PX4.mode_name((4 << 16) | (6 << 24)) == "LAND"
    assert ARDUPILOT.mode_name(4) == "GUIDED"
    params = {p.name: p.value for p in PX4.failsafe_params(FlightConfig(on_abort="hold"),
                                                                (0.0, 0.0), 0.0)}  # fmt: skip
    assert params["COM_OBL_RC_ACT"] == 5 and params["NAV_DLL_ACT"] == 1
    land = dict((p.name, p.value) for p in PX4.failsafe_params(FlightConfig(), (0.0, 0.0), 0.0))
    assert land["COM_OBL_RC_ACT"] == 4 and land["NAV_DLL_ACT"] == 3
    assert land["GF_MAX_HOR_DIST"] >= math.hypot(120, 120)
