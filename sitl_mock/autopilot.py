"""The seam between a vehicle and its firmware: what every autopilot flavour provides.

A :class:`~sitl_mock.vehicle.Vehicle` holds the state and flies the current :class:`Mode` with
:mod:`sitl_mock.guidance`. Everything that differs between firmwares is one class that
implements :class:`Autopilot`, bound to one vehicle:

- identity on the wire: the HEARTBEAT's MAV_AUTOPILOT, AUTOPILOT_VERSION's capabilities and
  version, how a :class:`Mode` is numbered in ``custom_mode``;
- the parameter table (names, defaults, types, their encoding in PARAM_VALUE) and which
  parameters set the airframe and the guidance;
- what a command does (COMMAND_LONG / COMMAND_INT, SET_MODE), when arming is allowed, and the
  failsafes and mode transitions checked around every step.

:class:`sitl_mock.px4.PX4` is the one flavour today. An ArduCopter flavour would be
``sitl_mock/ardupilot.py`` beside it (MAV_AUTOPILOT_ARDUPILOTMEGA, plain mode numbers, GUIDED
for both offboard and takeoff, its own arming checks and FS_* failsafes), chosen per vehicle
with :attr:`sitl_mock.vehicle.VehicleConfig.autopilot`. The vehicle, the guidance and the link
would not change.

The vocabulary both sides share lives here too: :class:`Mode`, :class:`LandedState`,
:class:`Result`, :class:`BatteryState`, the MAV_CMD and MAV_PARAM_TYPE numbers.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from typing import TYPE_CHECKING, ClassVar, Protocol

if TYPE_CHECKING:
    from sitl_mock.guidance import GuidanceParams
    from sitl_mock.vehicle import Vehicle

__all__ = [
    "CMD_COMPONENT_ARM_DISARM",
    "CMD_DO_CHANGE_SPEED",
    "CMD_DO_FLIGHTTERMINATION",
    "CMD_DO_REPOSITION",
    "CMD_DO_SET_MODE",
    "CMD_NAV_LAND",
    "CMD_NAV_RETURN_TO_LAUNCH",
    "CMD_NAV_TAKEOFF",
    "CMD_PREFLIGHT_REBOOT_SHUTDOWN",
    "PARAM_INT32",
    "PARAM_REAL32",
    "Autopilot",
    "BatteryState",
    "LandedState",
    "Mode",
    "Result",
]

# MAV_CMD values a flavour handles (the link handles the message-protocol ones itself).
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_DO_CHANGE_SPEED = 178
CMD_DO_FLIGHTTERMINATION = 185
CMD_DO_REPOSITION = 192
CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
CMD_COMPONENT_ARM_DISARM = 400

# MAV_PARAM_TYPE values of the parameter tables.
PARAM_INT32 = 6
PARAM_REAL32 = 9


class Result(enum.IntEnum):
    """MAV_RESULT, as COMMAND_ACK carries it."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Mode(enum.Enum):
    """What the vehicle flies. Firmware-neutral: each flavour numbers the modes its own way
    (:meth:`Autopilot.custom_mode`) and decides which of them it can enter."""

    HOLD = "hold"
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    OFFBOARD = "offboard"


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class BatteryState(enum.Enum):
    """The battery as the firmware's thresholds classify it."""

    OK = "ok"
    LOW = "low"
    CRITICAL = "critical"


class Autopilot(Protocol):
    """One firmware's rules, bound to one vehicle (``flavour(vehicle)``).

    The class attributes are what is known before any vehicle exists (the parameter table,
    the sped-up test settings); the methods read and change the bound vehicle.
    """

    name: ClassVar[str]
    """Short name, for logs ("px4")."""
    mav_autopilot: ClassVar[int]
    """MAV_AUTOPILOT in the HEARTBEAT."""
    capabilities: ClassVar[int]
    """MAV_PROTOCOL_CAPABILITY bits in AUTOPILOT_VERSION."""
    flight_sw_version: ClassVar[int]
    """AUTOPILOT_VERSION.flight_sw_version."""
    param_defaults: ClassVar[Mapping[str, tuple[float, int]]]
    """Parameter name -> (default, MAV_PARAM_TYPE)."""
    fast_params: ClassVar[Mapping[str, float]]
    """Parameter overrides of :meth:`sitl_mock.vehicle.VehicleConfig.fast`."""

    def __init__(self, vehicle: Vehicle) -> None: ...

    # ---------------------------------------------------------------- parameters
    def initial_params(self) -> dict[str, float]:
        """The vehicle's parameter values at boot, before its config's overrides."""
        ...

    def param_changed(self, name: str, value: float) -> None:
        """``name`` was just set to ``value``: apply its effect (airframe limits, speeds)."""
        ...

    def guidance_params(self) -> GuidanceParams:
        """The speeds and altitudes the guidance flies with, from the current parameters."""
        ...

    def encode_param(self, value: float, ptype: int) -> float:
        """A parameter value as PARAM_VALUE's float field carries it."""
        ...

    def decode_param(self, value: float, ptype: int) -> float:
        """PARAM_SET's float field back to a value (NaN where it cannot be read)."""
        ...

    # ---------------------------------------------------------------- modes and commands
    def custom_mode(self, mode: Mode) -> int:
        """HEARTBEAT.custom_mode of ``mode``."""
        ...

    def set_mode(self, base_mode: int, custom_mode: int) -> Result:
        """A SET_MODE message."""
        ...

    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool) -> Result:
        """A MAV_CMD with params ``p`` (7 values; COMMAND_INT's x/y as given)."""
        ...

    # ---------------------------------------------------------------- checks
    def armable(self) -> bool:
        """The prearm checks: SYS_STATUS's PREARM_CHECK bit, and whether arming may succeed."""
        ...

    def battery_state(self) -> BatteryState:
        """The battery level against the firmware's thresholds."""
        ...

    def check_failsafes(self) -> None:
        """Before each step's guidance: trigger whatever failsafe is due."""
        ...

    def after_step(self) -> None:
        """After each step's motion: mode completions and auto-disarm."""
        ...
