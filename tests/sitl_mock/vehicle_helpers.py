"""Driving one :class:`~sitl_mock.vehicle.Vehicle` in simulated time: no sockets, no clock.

PX4 vehicles (:func:`airborne`, :func:`in_offboard`) and ArduCopter ones (:func:`copter`,
:func:`copter_airborne`); readers that go through a call (:func:`mode`, :func:`landed`...) so
that mypy does not narrow an attribute across steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl_mock.ardupilot import ArduCopter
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
    "GCS",
    "HOME",
    "NAN7",
    "POS_MASK",
    "VEL_MASK",
    "airborne",
    "arm",
    "armed",
    "booted",
    "copter",
    "copter_airborne",
    "custom_mode",
    "disarm",
    "in_offboard",
    "landed",
    "mode",
    "offboard",
    "run",
    "run_until",
    "set_mode",
    "slow_copter",
    "sp_vel",
    "texts",
]

HOME = (47.397742, 8.545594, 488.0)
DT = 0.02
VEL_MASK = 0x9C7  # what MAVSDK's set_velocity_ned sends
POS_MASK = 0xFF8  # position only: velocity, acceleration, yaw and yaw rate ignored
#: The controller's system id and MAV_TYPE_GCS.
GCS = (245, 6)
#: NAV_TAKEOFF as MAVSDK sends it to PX4: every param NaN.
NAN7 = (math.nan,) * 7


def run(v: Vehicle, seconds: float, each: Callable[[Vehicle], object] | None = None) -> None:
    for _ in range(round(seconds / DT)):
        if each is not None:
            each(v)
        v.step(DT)


def run_until(
    v: Vehicle,
    pred: Callable[[Vehicle], bool],
    within: float,
    each: Callable[[Vehicle], object] | None = None,
) -> float:
    """Step until ``pred(v)``; the simulated time it took (AssertionError after ``within``)."""
    t0 = v.t
    while not pred(v):
        if v.t - t0 > within:
            raise AssertionError(f"not within {within} s of simulated time")
        if each is not None:
            each(v)
        v.step(DT)
    return v.t - t0


def sp_vel(v: Vehicle, vn: float, ve: float, vd: float, frame: int = 1, yaw: float = 0.0) -> None:
    v.set_position_target(frame, VEL_MASK, (0, 0, 0), (vn, ve, vd), (0, 0, 0), yaw, 0.0)


def mode(v: Vehicle) -> Mode:
    """Read through a call: mypy would narrow the attribute across steps."""
    return v.mode


def custom_mode(v: Vehicle) -> int:
    return v.custom_mode


def landed(v: Vehicle) -> LandedState:
    return v.landed_state


def armed(v: Vehicle) -> bool:
    return v.armed


def texts(v: Vehicle) -> list[str]:
    return list(v.history)


def arm(v: Vehicle) -> Result:
    return v.command(CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0))


def disarm(v: Vehicle) -> Result:
    return v.command(CMD_COMPONENT_ARM_DISARM, (0, 0, 0, 0, 0, 0, 0))


def set_mode(v: Vehicle, main: int, sub: int = 0) -> Result:
    """DO_SET_MODE with the custom-mode flag: PX4's (main, sub), ArduCopter's number."""
    return v.command(CMD_DO_SET_MODE, (1, main, sub, 0, 0, 0, 0))


def offboard(v: Vehicle) -> Result:
    return set_mode(v, 6)


def airborne(**params: float) -> Vehicle:
    """A fast PX4 vehicle hovering at MIS_TAKEOFF_ALT in AUTO.LOITER."""
    v = Vehicle(1, HOME, config=VehicleConfig.fast(**params))
    run(v, 0.3)
    assert arm(v) is Result.ACCEPTED
    assert v.command(CMD_NAV_TAKEOFF, NAN7) is Result.ACCEPTED
    run(v, 4.0)
    assert v.mode is Mode.HOLD and v.in_air
    assert abs(v.state.height() - v.params["MIS_TAKEOFF_ALT"]) < 0.05
    return v


def in_offboard(vel: tuple[float, float, float] = (0.0, 0.0, 0.0), **params: float) -> Vehicle:
    """:func:`airborne`, then in OFFBOARD after half a second of setpoints ``vel``."""
    v = airborne(**params)
    run(v, 0.5, lambda x: sp_vel(x, *vel))
    assert offboard(v) is Result.ACCEPTED
    assert v.mode is Mode.OFFBOARD
    return v


def copter(**params: float) -> Vehicle:
    """A fast ArduCopter vehicle, booted (its EKF on GPS), disarmed in STABILIZE."""
    return booted(VehicleConfig.fast_for(ArduCopter, **params))


def slow_copter(**params: float) -> Vehicle:
    """:func:`copter` with ArduCopter's default airframe, parameters and delays."""
    return booted(VehicleConfig(autopilot=ArduCopter, params=params))


def booted(cfg: VehicleConfig) -> Vehicle:
    """A vehicle of ``cfg``, stepped until it can arm and fly."""
    v = Vehicle(1, HOME, config=cfg)
    run_until(v, lambda x: x.healthy, 60.0)
    return v


def copter_airborne(alt: float = 4.0, **params: float) -> Vehicle:
    """A fast ArduCopter vehicle hovering at ``alt`` m in GUIDED after NAV_TAKEOFF."""
    v = copter(**params)
    assert set_mode(v, 4) is Result.ACCEPTED
    assert arm(v) is Result.ACCEPTED
    assert v.command(CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt)) is Result.ACCEPTED
    run_until(v, lambda x: x.mode is Mode.HOLD and x.in_air, 10.0)
    run(v, 1.0)
    assert abs(v.state.height() - alt) < 0.05 and v.autopilot.mode_name() == "GUIDED"
    return v
