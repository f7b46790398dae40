"""sitl_mock: a pure-Python MAVLink vehicle fleet that MAVSDK 4 flies, with PX4's or
ArduCopter's rules per vehicle.

``python -m sitl_mock --count N --base-port P`` runs N vehicles; the one with system id s
sends to ``127.0.0.1:P+s-1`` (listen with ``udpin://127.0.0.1:P+s-1``). From Python:
:mod:`sitl_mock.testing` (:class:`MockFleet`, in-process), :mod:`sitl_mock.process`
(:class:`MockFleetProcess`, a subprocess), :mod:`sitl_mock.pytest_plugin` (the fixtures).
Imports nothing from apf_mav.

The vehicle: :mod:`~sitl_mock.vehicle` (state and a pure ``step``) composes
:mod:`~sitl_mock.px4` (PX4's rules: commands, arming, modes, failsafes, parameters) or
:mod:`~sitl_mock.ardupilot` (ArduCopter's), both behind the
:class:`~sitl_mock.autopilot.Autopilot` seam, with
:mod:`~sitl_mock.guidance` (what each mode flies) on :mod:`~sitl_mock.dynamics` (point mass).
On the wire: :mod:`~sitl_mock.framing` (frames, packing, the packet recorder),
:mod:`~sitl_mock.telemetry` (what is sent and when), :mod:`~sitl_mock.link` (the UDP socket
and the dispatch of what arrives). Around them: :mod:`~sitl_mock.fleet` (the real-time loop),
:mod:`~sitl_mock.referee` (contacts), :mod:`~sitl_mock.faults`, :mod:`~sitl_mock.mission`,
:mod:`~sitl_mock.geo`, :mod:`~sitl_mock.ports`.
"""

from sitl_mock.ardupilot import ArduCopter
from sitl_mock.autopilot import Autopilot, LandedState, Mode, Result
from sitl_mock.dynamics import AirframeParams
from sitl_mock.faults import FaultSpecError, VehicleFaults
from sitl_mock.fleet import Fleet
from sitl_mock.mission import MissionError, MockMission, MockVehicleSpec, load_mission
from sitl_mock.px4 import PX4
from sitl_mock.referee import Contact, Obstacle, Referee
from sitl_mock.vehicle import AUTOPILOTS, Vehicle, VehicleConfig, VehicleSnapshot, autopilot_named

__all__ = [
    "AUTOPILOTS",
    "PX4",
    "AirframeParams",
    "ArduCopter",
    "Autopilot",
    "Contact",
    "FaultSpecError",
    "Fleet",
    "LandedState",
    "MissionError",
    "MockMission",
    "MockVehicleSpec",
    "Mode",
    "Obstacle",
    "Referee",
    "Result",
    "Vehicle",
    "VehicleConfig",
    "VehicleFaults",
    "VehicleSnapshot",
    "autopilot_named",
    "load_mission",
]
