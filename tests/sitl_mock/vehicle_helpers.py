"""Driving one :class:`~sitl_mock.vehicle.Vehicle` in simulated time: no sockets, no clock.

Imported by name, ``from vehicle_helpers import ...``, like :mod:`mock_helpers`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl_mock.autopilot import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_SET_MODE,
    CMD_NAV_TAKEOFF,
    LandedState,
    Mode,
    Result,
)
from sitl_mock.vehicle import Vehicle, VehicleConfig

__all__ = [
    "DT",
    "HOME",
    "POS_MASK",
    "VEL_MASK",
    "airborne",
    "arm",
    "armed",
    "in_offboard",
    "landed",
    "mode",
    "offboard",
    "run",
    "sp_vel",
]

HOME = (47.397742, 8.545594, 488.0)
DT = 0.02
VEL_MASK = 0x9C7  # what MAVSDK's set_velocity_ned sends
POS_MASK = 0xFF8  # position only: velocity, acceleration, yaw and yaw rate ignored


def run(v: Vehicle, seconds: float, each: Callable[[Vehicle], object] | None = None) -> None:
    for _ in range(round(seconds / DT)):
        if each is not None:
            each(v)
        v.step(DT)


def sp_vel(v: Vehicle, vn: float, ve: float, vd: float, frame: int = 1, yaw: float = 0.0) -> None:
    v.set_position_target(frame, VEL_MASK, (0, 0, 0), (vn, ve, vd), (0, 0, 0), yaw, 0.0)


def mode(v: Vehicle) -> Mode:
    """Read through a call: mypy would narrow the attribute across steps."""
    return v.mode


def landed(v: Vehicle) -> LandedState:
    return v.landed_state


def armed(v: Vehicle) -> bool:
    return v.armed


def arm(v: Vehicle) -> Result:
    return v.command(CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0))


def offboard(v: Vehicle) -> Result:
    return v.command(CMD_DO_SET_MODE, (1, 6, 0, 0, 0, 0, 0))


def airborne(**params: float) -> Vehicle:
    """A fast vehicle hovering at MIS_TAKEOFF_ALT in HOLD."""
    v = Vehicle(1, HOME, config=VehicleConfig.fast(**params))
    run(v, 0.3)
    assert arm(v) is Result.ACCEPTED
    assert v.command(CMD_NAV_TAKEOFF, (0, 0, 0, 0, math.nan, math.nan, math.nan)) is Result.ACCEPTED
    run(v, 4.0)
    assert v.mode is Mode.HOLD and v.in_air
    return v


def in_offboard(vel: tuple[float, float, float] = (0.0, 0.0, 0.0), **params: float) -> Vehicle:
    """:func:`airborne`, then in OFFBOARD after half a second of setpoints ``vel``."""
    v = airborne(**params)
    run(v, 0.5, lambda x: sp_vel(x, *vel))
    assert offboard(v) is Result.ACCEPTED
    assert v.mode is Mode.OFFBOARD
    return v
