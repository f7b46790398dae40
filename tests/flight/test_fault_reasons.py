"""Which reason a vehicle fault gives: a position source gone quiet, or the whole link."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.flight.failsafes import FleetWatch, vehicle_faults
from apf_mav.flight.link import Sample, VehicleState
from apf_mav.mission import Origin

WATCH = FleetWatch(ids=("leader", "f1"), leader=0, link_timeout_s=1.0, min_separation=1.5)
NOW = 100.0


def state(sid: int, heard_ago: float, position_ago: float) -> VehicleState:
    s = VehicleState(sid, mode="OFFBOARD", gps_ok=True, battery=0.9)
    s.last_heard = NOW - heard_ago
    s.sample = Sample(1, (47.4, 8.5, 500.0), (0.0, 0.0, 0.0), NOW - position_ago,
                      Origin(lat=47.4, lon=8.5, alt=488.0))  # fmt: skip
    return s


@pytest.mark.parametrize(
    ("heard_ago", "reason"),
    [(0.1, "f1: no position for 1.1 s"), (0.9, "f1: link lost (no position for 1.1 s")],
    ids=["positions-only", "whole-link"],
)
def test_a_stale_position_names_the_link_when_nothing_else_is_heard(
    heard_ago: float, reason: str
) -> None:
    """Positions 1.1 s old: with the rest of the telemetry still arriving, the position
    source is gone; with nothing heard for 0.9 s either (the last message trailed the last
    position when the link died), the link is."""
    states = [state(1, 0.05, 0.05), state(2, heard_ago, 1.1)]
    fault = vehicle_faults(states, ["OFFBOARD"] * 2, np.ones(2, bool), NOW, WATCH)
    assert fault is not None and fault.lost == (1,)
    assert fault.reason.startswith(reason), fault.reason
