"""The MAVLink enum values and bits the project reads and writes, named once.

From MAVLink's ``common.xml``: ``MAV_AUTOPILOT``, ``MAV_MODE_FLAG``,
``MAV_SYS_STATUS_SENSOR``, ``MAV_LANDED_STATE``, the ``MAV_TYPE`` values of things that
are not vehicles, and the ids of the messages more than one layer names.
"""

from __future__ import annotations

__all__ = [
    "CONTROLLER_COMPONENT",
    "HOME_POSITION",
    "LANDED_IN_AIR",
    "LANDED_ON_GROUND",
    "LANDED_UNDEFINED",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_INVALID",
    "MAV_AUTOPILOT_PX4",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_TYPE_GCS",
    "NOT_VEHICLE_TYPES",
    "SENSOR_GPS",
    "SENSOR_HEALTH_BASIC",
    "SENSOR_PREARM_CHECK",
]

#: MAV_AUTOPILOT: the ``autopilot`` field of a HEARTBEAT.
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12

#: MAV_MODE_FLAG bits of a HEARTBEAT's ``base_mode``.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

#: MAV_SYS_STATUS_SENSOR bits of SYS_STATUS: the basic sensors (3-D gyro, accelerometer,
#: magnetometer, absolute pressure, AHRS), GPS, and the pre-arm check.
SENSOR_HEALTH_BASIC = 1 | 2 | 4 | 8 | 0x200000
SENSOR_GPS = 32
SENSOR_PREARM_CHECK = 0x10000000

#: MAV_LANDED_STATE of EXTENDED_SYS_STATE: undefined, on the ground, and the airborne ones
#: (in air, taking off, landing).
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = (2, 3, 4)

#: MAV_TYPE values of things that are not vehicles: GCS 6, ONBOARD_CONTROLLER 18,
#: GIMBAL 26, ADSB 27, CAMERA 30, CHARGING_STATION 31, ... (their heartbeats are ignored).
NOT_VEHICLE_TYPES = frozenset({6, 18, 26, 27, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39})

#: The controller's MAVLink component id (MAV_COMP_ID_MISSIONPLANNER) and HEARTBEAT type
#: (MAV_TYPE_GCS): it commands the fleet from outside the vehicles, as a ground station
#: does, and autopilots send their STATUSTEXT reasons to ground stations only (PX4).
CONTROLLER_COMPONENT = 190
MAV_TYPE_GCS = 6

#: Message ids: HOME_POSITION (requested by the flight's link, decoded by the log reader).
HOME_POSITION = 242
