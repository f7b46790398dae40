"""The re-planner against a flight's own log: the setpoints it sent, reproduced."""

from __future__ import annotations

import numpy as np

from apf_mav.control.setpoints import CATCH_GAIN, FINISH_GAIN
from apf_mav.logs.replan import GOAL_DISTANCE_DIAGNOSTIC, replan
from apf_mav.logs.series import TelemetryLog, VehicleLog
from apf_mav.mission import Mission

#: Within this distance (m) of its goal or slot a vehicle's setpoint direction turns on the
#: millimetres between consecutive position samples, which the recorded goal distance
#: cannot tell apart: the re-planner may take the neighbouring sample there.
NEAR_TARGET = 0.02
#: There the setpoint closes in at a gain × the distance (the leader's slow-down, a
#: follower's catch-up): two samples both within NEAR_TARGET lie at most 2 × NEAR_TARGET
#: apart, so the setpoints they give differ by at most this much (m/s). A CI run once
#: measured 0.0100 m/s, from two samples a centimetre apart.
NEAR_DIFF = 2 * NEAR_TARGET * max(FINISH_GAIN, CATCH_GAIN)


def near_target(vehicle: VehicleLog, tick_t: np.ndarray) -> np.ndarray:
    """Ticks at which ``vehicle`` was within :data:`NEAR_TARGET` of where it was going (the
    planner's recorded goal or slot distance)."""
    rho = vehicle.diagnostics[GOAL_DISTANCE_DIAGNOSTIC]
    k = np.clip(np.searchsorted(rho.t, tick_t - 1e-9), 0, len(rho.t) - 1)
    return np.asarray(rho.values[k, 0] < NEAR_TARGET)


def assert_replanned(
    log: TelemetryLog, mission: Mission, *, far: float, ticks: int
) -> None:
    """Every mission vehicle's setpoints re-planned within ``far`` m/s of those sent (at
    least ``ticks`` of them), and within :data:`NEAR_DIFF` near its target."""
    r = replan(log, mission)
    assert r.window is not None
    for v in mission.vehicles:
        diff = np.linalg.norm(r.replanned[v.id] - r.recorded[v.id], axis=1)
        close = near_target(log.vehicles[v.system_id], r.tick_t[v.id])
        assert (~close).sum() > ticks, (v.id, r.compared)
        assert diff[~close].max() < far, (v.id, float(diff[~close].max()))
        assert diff[close].max(initial=0.0) <= NEAR_DIFF, (v.id, float(diff[close].max()))
