"""What differs between autopilots, behind one interface: each autopilot is one class
(:mod:`~apf_mav.mavlink.px4`, :mod:`~apf_mav.mavlink.ardupilot`), chosen once from the
HEARTBEAT's ``autopilot`` field (:func:`~apf_mav.mavlink.autopilots.autopilot_for`).

Everything the flight must do differently on one autopilot is asked of it here: its mode
names, the mode it is flown in, the mode "hold" puts it in, what makes it ready to arm, the
parameters that make it land or hold by itself when the controller dies, how its take-off
altitude is set, which refusals are worth retrying, and how its velocity responds to a
setpoint (for the barrier). The measured facts behind each are in docs/design.md §5.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

from apf_mav.control.barrier import Lag
from apf_mav.mission import FlightConfig

__all__ = ["Autopilot", "Lag", "Param", "VehicleView"]


class Param(NamedTuple):
    """An autopilot parameter to set.

    ``mask``: only these bits of an integer parameter are set to ``value``'s, the others
    keep the vehicle's current value (``None``: the whole value).
    """

    name: str
    value: float
    is_int: bool
    mask: int | None = None


class VehicleView(NamedTuple):
    """What an autopilot needs to know of a vehicle to say what it is doing."""

    mode: str
    armed: bool
    landed_state: int
    system_status: int


class Autopilot(ABC):
    """One autopilot's modes, readiness, parameters and response."""

    #: The autopilot's name, as the summary shows it.
    name: str
    #: The mode a vehicle flown by the controller is in (PX4 OFFBOARD; ArduPilot GUIDED,
    #: to which MAVSDK maps offboard).
    commanded_mode: str
    #: The mode MAVSDK's ``hold()`` puts the vehicle in (PX4 HOLD; ArduCopter BRAKE).
    hold_mode: str
    #: The mode the autopilot climbs in after a take-off command, if it has one of its own
    #: (PX4 TAKEOFF; ArduCopter stays GUIDED).
    takeoff_mode: str | None = None
    #: The parameter that sets the take-off altitude, or None: the altitude goes with the
    #: take-off command.
    takeoff_altitude_param: str | None = None
    #: The custom_mode a vehicle is switched to before arming (a mode it can arm in: PX4
    #: refuses in OFFBOARD — where a landing from offboard leaves it — ArduCopter arms in
    #: GUIDED here), or None.
    arm_in_mode: int | None = None
    #: How the airframe's velocity follows a setpoint, until measured otherwise.
    lag: Lag

    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """A HEARTBEAT's ``custom_mode`` as a name (``OFFBOARD``, ``HOLD``, ``GUIDED`` …)."""

    @abstractmethod
    def failsafe_params(
        self,
        flight: FlightConfig,
        home_xy: tuple[float, float],
        ground: float,
        controller_system_id: int,
    ) -> list[Param]:
        """The parameters to set before flying, so that the vehicle holds or lands by itself
        if the controller dies (and never needs a ground station to arm)."""

    def mode_command(self, custom_mode: int) -> tuple[int, int]:
        """DO_SET_MODE's param2 and param3 for ``custom_mode`` (ArduPilot: the mode number)."""
        return custom_mode, 0

    def takeoff_params(self, altitude: float) -> list[Param]:
        """The parameters that set the take-off altitude (m above home), if the autopilot
        takes it from a parameter rather than from the take-off command."""
        return []

    def not_ready(self, view: VehicleView) -> list[str]:
        """What this autopilot still lacks to be armed and flown, beyond what every vehicle
        needs (sensors, position, home, armable, :attr:`arm_in_mode`)."""
        return []

    def retry_refusal(self, reason: str, said: str | None) -> bool:
        """Is a refused arming or mode change (MAVSDK's ``reason``, the autopilot's last
        STATUSTEXT ``said``) worth retrying for a while (a check still settling)?"""
        return False

    def doing(self, view: VehicleView, in_air: bool) -> str:
        """What the vehicle is doing, in words, for the summary."""
        if not in_air:
            return "landed, armed" if view.armed else "landed, disarmed"
        if view.mode == "LAND" or view.landed_state == LANDING:
            return "landing"
        if view.mode == self.hold_mode:
            return "holding"
        if view.mode == self.commanded_mode:
            return f"flying ({self.commanded_mode})"
        return f"in the air ({view.mode})"

    def __repr__(self) -> str:
        return f"<{self.name}>"


#: MAV_LANDED_STATE_LANDING.
LANDING = 4
