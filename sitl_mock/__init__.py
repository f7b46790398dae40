"""sitl_mock: a pure-Python, PX4-flavoured MAVLink vehicle fleet that MAVSDK 4 flies.

``python -m sitl_mock --count N --base-port P`` runs N vehicles; the one with system id s
sends to ``127.0.0.1:P+s-1`` (listen with ``udpin://127.0.0.1:P+s-1``). From Python, see
:mod:`sitl_mock.testing` (:class:`MockFleet`, :class:`MockFleetProcess`, the ``mock_fleet``
fixture). Imports nothing from apf_mav.

Modules: :mod:`~sitl_mock.dynamics` (point mass), :mod:`~sitl_mock.vehicle` (PX4 modes and
failsafes, pure ``step``), :mod:`~sitl_mock.link` (MAVLink over UDP, tlog),
:mod:`~sitl_mock.fleet` (the real-time loop), :mod:`~sitl_mock.referee` (contacts),
:mod:`~sitl_mock.faults`, :mod:`~sitl_mock.mission`, :mod:`~sitl_mock.geo`.
"""

from sitl_mock.dynamics import AirframeParams
from sitl_mock.faults import FaultSpecError, VehicleFaults
from sitl_mock.fleet import Fleet
from sitl_mock.mission import MissionError, MockMission, MockVehicleSpec, load_mission
from sitl_mock.referee import Contact, Obstacle, Referee
from sitl_mock.vehicle import LandedState, Mode, Result, Vehicle, VehicleConfig, VehicleSnapshot

__all__ = [
    "AirframeParams",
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
    "load_mission",
]
