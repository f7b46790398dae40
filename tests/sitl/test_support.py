"""The SITL suites' own health check, against SYS_STATUS sent over loopback UDP: it runs in
the fast suite (no autopilot needed), so a check that could never find a sick instance, or
never let a healthy one through, fails here."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
from pymavlink import mavutil

from sitl_mock.ports import free_base_port
from tests.sitl.support import sick_instances, unhealthy_sensors

M = mavutil.mavlink
#: Gyro, accelerometer, compass, barometer, GPS: what PX4 SIH reports present and enabled.
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
)


def test_only_present_and_enabled_sensors_can_be_unhealthy() -> None:
    mag = M.MAV_SYS_STATUS_SENSOR_3D_MAG
    assert unhealthy_sensors(SENSORS, SENSORS, SENSORS) == []
    assert unhealthy_sensors(SENSORS, SENSORS, SENSORS & ~mag) == ["3D_MAG"]
    assert unhealthy_sensors(SENSORS, SENSORS & ~mag, SENSORS & ~mag) == []  # disabled
    assert unhealthy_sensors(SENSORS & ~mag, SENSORS, SENSORS & ~mag) == []  # absent
    battery = M.MAV_SYS_STATUS_SENSOR_BATTERY
    assert unhealthy_sensors(SENSORS | battery, SENSORS | battery, SENSORS & ~mag) == [
        "3D_MAG",
        "BATTERY",
    ]


class Autopilots:
    """Instances sending SYS_STATUS to a port at 10 Hz, each with the health it is set to."""

    def __init__(self, port: int, health: dict[int, int]) -> None:
        self.health = health
        self._stop = threading.Event()
        self._links = {
            sid: mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sid)
            for sid in health
        }
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for sid, link in self._links.items():
                h = self.health[sid]
                link.mav.sys_status_send(SENSORS, SENSORS, h, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
            time.sleep(0.1)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for link in self._links.values():
            link.close()


@pytest.fixture
def port() -> int:
    return free_base_port(1)


@pytest.fixture
def autopilots(port: int) -> Iterator[Autopilots]:
    fleet = Autopilots(port, {1: SENSORS, 2: SENSORS, 3: SENSORS})
    yield fleet
    fleet.close()


def test_healthy_instances_pass_after_the_steady_time(port: int, autopilots: Autopilots) -> None:
    t0 = time.monotonic()
    assert sick_instances(f"udpin:127.0.0.1:{port}", (1, 2, 3), within=5.0, steady=0.5) == {}
    assert 0.5 <= time.monotonic() - t0 < 3.0


def test_a_sick_instance_is_named_with_its_sensors(port: int, autopilots: Autopilots) -> None:
    autopilots.health[3] = SENSORS & ~M.MAV_SYS_STATUS_SENSOR_3D_MAG
    sick = sick_instances(f"udpin:127.0.0.1:{port}", (1, 2, 3), within=1.5, steady=0.5)
    assert sick == {3: ["3D_MAG"]}


def test_a_silent_instance_is_sick(port: int, autopilots: Autopilots) -> None:
    sick = sick_instances(f"udpin:127.0.0.1:{port}", (1, 2, 3, 4), within=1.0, steady=0.3)
    assert sick == {4: ["no SYS_STATUS"]}


def test_a_sensor_that_drops_out_restarts_the_steady_time(
    port: int, autopilots: Autopilots
) -> None:
    """Unhealthy for a moment, then healthy: passed only once healthy the whole steady
    time since."""

    def glitch() -> None:
        autopilots.health[2] = SENSORS & ~M.MAV_SYS_STATUS_SENSOR_GPS
        time.sleep(0.5)
        autopilots.health[2] = SENSORS

    t0 = time.monotonic()
    threading.Thread(target=glitch, daemon=True).start()
    assert sick_instances(f"udpin:127.0.0.1:{port}", (1, 2, 3), within=5.0, steady=1.0) == {}
    assert time.monotonic() - t0 >= 1.4
