"""What differs between autopilots, behind one interface: each autopilot is one class
(:mod:`~apf_mav.mavlink.px4`, :mod:`~apf_mav.mavlink.ardupilot`), chosen once from the
HEARTBEAT's ``autopilot`` field (:func:`~apf_mav.mavlink.autopilots.autopilot_for`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

from apf_mav.mission import FlightConfig

__all__ = ["Autopilot", "Param"]


class Param(NamedTuple):
    """An autopilot parameter to set: name, value, and whether it is an integer parameter."""

    name: str
    value: float
    is_int: bool


class Autopilot(ABC):
    """One autopilot's modes and failsafe parameters.

    ``mode_name(custom_mode)`` decodes a HEARTBEAT; :attr:`commanded_mode` is the mode the
    vehicle is in while the controller flies it; :meth:`failsafe_params` lists the
    parameters preflight sets so that the vehicle holds or lands by itself if the
    controller dies.
    """

    #: The autopilot's name, as the summary shows it.
    name: str
    #: The mode a vehicle flown by the controller is in (PX4 OFFBOARD; ArduPilot GUIDED,
    #: to which MAVSDK maps offboard).
    commanded_mode: str

    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """A HEARTBEAT's ``custom_mode`` as a name (``OFFBOARD``, ``HOLD``, ``GUIDED`` …)."""

    @abstractmethod
    def failsafe_params(
        self, flight: FlightConfig, home_xy: tuple[float, float], ground: float
    ) -> list[Param]:
        """The parameters to set before flying."""

    def __repr__(self) -> str:
        return f"<{self.name}>"
