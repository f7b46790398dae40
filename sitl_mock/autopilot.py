"""The seam between a vehicle and its firmware: what every autopilot flavour provides.

A :class:`~sitl_mock.vehicle.Vehicle` holds the state and flies the current :class:`Mode` with
:mod:`sitl_mock.guidance`. Everything that differs between firmwares is one class that
implements :class:`Autopilot`, bound to one vehicle:

- identity on the wire: the HEARTBEAT's MAV_AUTOPILOT, MAV_TYPE, base_mode, custom_mode and
  system_status, AUTOPILOT_VERSION's capabilities and version, SYS_STATUS's sensor bits, the
  streams sent without being asked for, and who may hear STATUSTEXT;
- the boot: when home, position and the prearm checks come (:attr:`Autopilot.boot_times`);
- the parameter table (names, defaults, types, their encoding in PARAM_VALUE, what a PARAM_SET
  of the wrong type does) and which parameters set the airframe and the guidance;
- what a command does (COMMAND_LONG / COMMAND_INT, SET_MODE), which setpoints are obeyed, when
  arming is allowed, the failsafes and mode transitions checked around every step, and how long
  the land detector takes.

The flavours: :class:`sitl_mock.px4.PX4` and :class:`sitl_mock.ardupilot.ArduCopter`, chosen
per vehicle with :attr:`sitl_mock.vehicle.VehicleConfig.autopilot`. The vehicle, the guidance
and the link do not change with the flavour.

The vocabulary both sides share lives here too: :class:`Mode` (what the vehicle flies, not
what the firmware calls it), :class:`LandedState`, :class:`Result`, :class:`BatteryState`, the
MAV_CMD and MAV_PARAM_TYPE numbers.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from typing import TYPE_CHECKING, ClassVar, Protocol

if TYPE_CHECKING:
    from sitl_mock.dynamics import AirframeParams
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
    "CMD_RUN_PREARM_CHECKS",
    "FORCE_MAGIC",
    "INT_PARAM_RANGES",
    "PARAM_INT8",
    "PARAM_INT16",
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
CMD_RUN_PREARM_CHECKS = 401

#: param2 of COMPONENT_ARM_DISARM that forces arming or disarming past the checks (both
#: firmwares).
FORCE_MAGIC = 21196.0

# MAV_PARAM_TYPE values of the parameter tables.
PARAM_INT8 = 2
PARAM_INT16 = 4
PARAM_INT32 = 6
PARAM_REAL32 = 9
#: The range of each integer parameter type (values are saturated into it).
INT_PARAM_RANGES: Mapping[int, tuple[int, int]] = {
    PARAM_INT8: (-(2**7), 2**7 - 1),
    PARAM_INT16: (-(2**15), 2**15 - 1),
    PARAM_INT32: (-(2**31), 2**31 - 1),
}


class Result(enum.IntEnum):
    """MAV_RESULT, as COMMAND_ACK carries it."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Mode(enum.Enum):
    """What the vehicle flies. Firmware-neutral: each flavour has its own modes (PX4's
    AUTO.LOITER, ArduCopter's BRAKE, LOITER and POSHOLD all fly HOLD; ArduCopter's GUIDED flies
    HOLD, TAKEOFF or OFFBOARD) and numbers them its own way (:meth:`Autopilot.custom_mode`)."""

    HOLD = "hold"
    """Stop and hold a position."""
    TAKEOFF = "takeoff"
    """Climb straight up to the take-off height."""
    LAND = "land"
    """Descend where the vehicle is, and land."""
    RTL = "rtl"
    """Climb, fly home, land."""
    OFFBOARD = "offboard"
    """Follow the external setpoints."""
    MANUAL = "manual"
    """A pilot's mode with the sticks centred (the mock has no RC): idle on the ground, holds in
    the air."""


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
    the boot, the streams, the sped-up test settings); the methods read and change the bound
    vehicle.
    """

    name: ClassVar[str]
    """Short name, for logs and the command line ("px4", "ardupilot")."""
    mav_autopilot: ClassVar[int]
    """MAV_AUTOPILOT in the HEARTBEAT."""
    mav_type: ClassVar[int]
    """MAV_TYPE in the HEARTBEAT."""
    capabilities: ClassVar[int]
    """MAV_PROTOCOL_CAPABILITY bits in AUTOPILOT_VERSION."""
    flight_sw_version: ClassVar[int]
    """AUTOPILOT_VERSION.flight_sw_version."""
    param_defaults: ClassVar[Mapping[str, tuple[float, int]]]
    """Parameter name -> (default, MAV_PARAM_TYPE)."""
    fast_params: ClassVar[Mapping[str, float]]
    """Parameter overrides of :meth:`sitl_mock.vehicle.VehicleConfig.fast`."""
    default_airframe: ClassVar[AirframeParams]
    """The airframe a vehicle flies unless its config names one."""
    boot_times: ClassVar[Mapping[str, float]]
    """Seconds from boot of each boot milestone the flavour knows (its own names)."""
    ready_milestone: ClassVar[str]
    """The milestone after which the vehicle can arm and fly:
    :attr:`sitl_mock.vehicle.VehicleConfig.ready_delay` moves it, and every other milestone
    with it in proportion."""
    default_rates: ClassVar[Mapping[int, float]]
    """Message id -> Hz of the streams sent without being asked for."""
    streams: ClassVar[frozenset[int]]
    """Message ids SET_MESSAGE_INTERVAL may start (the defaults among them)."""
    statustext_needs_gcs: ClassVar[bool]
    """STATUSTEXT only once a HEARTBEAT of MAV_TYPE_GCS came over the link (PX4), or to
    anyone (ArduPilot)."""
    heartbeat_on_arming: ClassVar[bool]
    """A HEARTBEAT goes out at once when the armed state changes (PX4), or only with the next
    1 Hz one (ArduPilot). Both send one at once on a mode change."""
    request_unavailable: ClassVar[Result]
    """REQUEST_MESSAGE's answer for a message the vehicle never sends."""

    def __init__(self, vehicle: Vehicle) -> None: ...

    # ---------------------------------------------------------------- parameters
    def initial_params(self) -> dict[str, float]:
        """The vehicle's parameter values at boot, before its config's overrides."""
        ...

    def param_changed(self, name: str, value: float, *, remote: bool) -> None:
        """``name`` was just set to ``value`` (``remote``: by PARAM_SET, not by the config or a
        test): apply its effect (airframe limits, speeds)."""
        ...

    def param_set_accepted(self, name: str, ptype: int) -> bool:
        """Whether a PARAM_SET of ``name`` typed ``ptype`` is applied (and answered)."""
        ...

    def guidance_params(self) -> GuidanceParams:
        """The speeds, altitudes and profiles the guidance flies with, from the parameters."""
        ...

    def encode_param(self, value: float, ptype: int) -> float:
        """A parameter value as PARAM_VALUE's float field carries it."""
        ...

    def decode_param(self, value: float, ptype: int) -> float:
        """PARAM_SET's float field back to a value (NaN where it cannot be read)."""
        ...

    # ---------------------------------------------------------------- identity on the wire
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of the firmware's current mode."""
        ...

    def mode_name(self) -> str:
        """The firmware's name of its current mode ("AUTO.LOITER", "BRAKE")."""
        ...

    def base_mode(self) -> int:
        """HEARTBEAT.base_mode (armed flag included)."""
        ...

    def system_status(self) -> int:
        """HEARTBEAT.system_status (MAV_STATE)."""
        ...

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS's (present, enabled, health) sensor bits, PREARM_CHECK included."""
        ...

    def global_position_known(self) -> bool:
        """Whether GLOBAL_POSITION_INT carries a position (else lat = lon = alt = 0)."""
        ...

    def local_position_known(self) -> bool:
        """Whether LOCAL_POSITION_NED is sent."""
        ...

    def home_known(self) -> bool:
        """Whether HOME_POSITION is set (and sent)."""
        ...

    def ekf_flags(self) -> int | None:
        """EKF_STATUS_REPORT's flags (ArduPilot's dialect; MAVSDK takes ArduPilot's position
        health from it), or None where the firmware does not send it."""
        ...

    # ---------------------------------------------------------------- inputs
    def heartbeat_from(self, system_id: int, mav_type: int) -> None:
        """A HEARTBEAT from another system arrived on the vehicle's link."""
        ...

    def set_mode(self, base_mode: int, custom_mode: int) -> Result:
        """A SET_MODE message."""
        ...

    def command(self, cmd: int, p: tuple[float, ...], *, is_int: bool) -> Result:
        """A MAV_CMD with params ``p`` (7 values; COMMAND_INT's x/y as given)."""
        ...

    def take_setpoint(self) -> bool:
        """A SET_POSITION_TARGET arrives: whether the vehicle takes it (else it is dropped).
        Taking it may change what the vehicle flies (ArduCopter's GUIDED)."""
        ...

    # ---------------------------------------------------------------- checks
    def armable(self) -> bool:
        """The prearm checks of the current mode: SYS_STATUS's PREARM_CHECK bit, and whether
        arming may succeed."""
        ...

    def battery_state(self) -> BatteryState:
        """The battery level against the firmware's thresholds."""
        ...

    def land_detect_delay(self) -> float:
        """Seconds from touchdown until the land detector says landed."""
        ...

    def takeoff_detected(self) -> None:
        """The vehicle just left the ground (the land detector's take-off)."""
        ...

    def landing_detected(self) -> None:
        """The land detector just said landed."""
        ...

    def check_failsafes(self) -> None:
        """Before each step's guidance: boot milestones, failsafes, timeouts."""
        ...

    def after_step(self) -> None:
        """After each step's motion: mode completions and auto-disarm."""
        ...
