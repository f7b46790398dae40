"""PX4 ULog files (pyulog): one vehicle, system id from MAV_SYS_ID, the same series as a
.tlog gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d
import pytest

from apf_mav.errors import TelemetryError
from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import summarise
from tests.logs.ulog_writer import ULogWriter

ORIGIN = (47.397742, 8.545594, 488.0)
START = 1_000_000  # µs since boot at the log's start


def flight_ulog(path: Path) -> Path:
    """System 3 flies east at 2 m/s for 10 s, 10 m up, from the origin: OFFBOARD for 6 s
    then HOLD; armed; airborne; its home at the origin; velocity setpoints 2 m/s east."""
    w = ULogWriter(START)
    w.parameter("MAV_SYS_ID", 3)
    w.topic("vehicle_global_position", [("uint64_t", "timestamp"), ("double", "lat"),
                                        ("double", "lon"), ("float", "alt")])  # fmt: skip
    w.topic("vehicle_local_position", [("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                                       ("float", "z"), ("float", "vx"), ("float", "vy"),
                                       ("float", "vz")])  # fmt: skip
    w.topic("vehicle_status", [("uint64_t", "timestamp"), ("uint8_t", "nav_state"),
                               ("uint8_t", "arming_state")])  # fmt: skip
    w.topic("vehicle_land_detected", [("uint64_t", "timestamp"), ("bool", "landed")])
    w.topic("trajectory_setpoint", [("uint64_t", "timestamp"), ("float[3]", "velocity")])
    w.topic("home_position", [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"),
                              ("float", "alt")])  # fmt: skip
    w.data("home_position", START, ORIGIN[0], ORIGIN[1], ORIGIN[2])
    for k in range(101):
        t = START + k * 100_000
        x = 0.2 * k
        lat, lon, alt = pymap3d.enu2geodetic(x, 0.0, 10.0, *ORIGIN)
        w.data("vehicle_global_position", t, float(lat), float(lon), float(alt))
        w.data("vehicle_local_position", t, 0.0, x, -10.0, 0.0, 2.0, 0.0)
        w.data("trajectory_setpoint", t, [0.0, 2.0, 0.0])
        if k % 10 == 0:
            w.data("vehicle_status", t, 14 if k < 60 else 4, 2)
            w.data("vehicle_land_detected", t, False)
    w.log(6, START + 500_000, "Armed by external command")
    return w.save(path)


def test_ulog_series(tmp_path: Path) -> None:
    log = read_log(flight_ulog(tmp_path / "flight.bin"), origin=ORIGIN)  # found by its magic
    assert log.format == "ulog" and list(log.vehicles) == [3]
    v = log.vehicles[3]
    assert len(v.t) == 101
    np.testing.assert_allclose(v.t, np.arange(101) / 10.0, atol=1e-9)
    np.testing.assert_allclose(v.position[:, 0], 2.0 * v.t, atol=1e-4)
    np.testing.assert_allclose(v.position[:, 1:], np.tile([0.0, 10.0], (101, 1)), atol=1e-4)
    np.testing.assert_allclose(v.velocity, np.tile([2.0, 0.0, 0.0], (101, 1)), atol=1e-6)
    assert list(v.mode[:6]) == ["OFFBOARD"] * 6 and list(v.mode[6:]) == ["HOLD"] * 5
    assert v.armed.all()
    np.testing.assert_allclose(v.setpoint_velocity, np.tile([2.0, 0.0, 0.0], (101, 1)))
    assert log.statustexts[0].text == "Armed by external command"
    assert log.statustexts[0].severity == 6
    (s,) = summarise(log).vehicles
    assert s.id == "sys3"
    assert s.path_length == pytest.approx(20.0, abs=1e-3)
    assert s.flight_time == pytest.approx(10.0)
    assert s.modes == pytest.approx({"OFFBOARD": 6.0, "HOLD": 4.0})


def test_ulog_origin_without_a_mission_is_its_home(tmp_path: Path) -> None:
    log = read_log(flight_ulog(tmp_path / "f.ulg"))
    assert log.origin_source == "first home_position of system 3"
    np.testing.assert_allclose(log.vehicles[3].position[0], [0.0, 0.0, 10.0], atol=1e-4)


def test_damaged_ulog(tmp_path: Path) -> None:
    data = flight_ulog(tmp_path / "f.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) * 2 // 3])
    log = read_log(cut, origin=ORIGIN)  # pyulog stops at the cut: a partial result
    assert 10 < len(log.vehicles[3].t) < 101
    garbage = tmp_path / "garbage.ulg"
    mid = len(data) // 2
    garbage.write_bytes(data[:mid] + b"\xff\x00\x44" * 50 + data[mid:])
    log = read_log(garbage, origin=ORIGIN)  # pyulog reports the damage: counted once
    assert log.skipped == 1
    assert 10 < len(log.vehicles[3].t) < 101  # what came before it
    headless = tmp_path / "headless.ulg"
    headless.write_bytes(data[:40])
    with pytest.raises(TelemetryError, match=r"headless\.ulg: "):
        read_log(headless)


def test_a_cut_ulog_says_it_is_cut(tmp_path: Path) -> None:
    """pyulog stops silently where a file ends inside a message: the cut is counted, and a
    file cut before its first position says it is cut (before: only "no vehicle
    positions"); cut inside its definitions, pyulog also reports corruption. A cut at a
    message boundary cannot be told from a whole file."""
    data = flight_ulog(tmp_path / "f.ulg").read_bytes()
    assert read_log(tmp_path / "f.ulg").skipped == 0
    in_data = tmp_path / "in_data.ulg"  # in the data section, before the first position
    in_data.write_bytes(data[:701])
    with pytest.raises(
        TelemetryError,
        match=r"in_data\.ulg: no vehicle positions in the ULog: the file is cut short, 1 byte\(s\)"
        r" into a message at byte 700, with no vehicle_global_position or vehicle_local_position"
        r" before the cut$",
    ):
        read_log(in_data)
    early = tmp_path / "early.ulg"
    early.write_bytes(data[:300])
    with pytest.raises(
        TelemetryError,
        match=r"early\.ulg: no vehicle positions in the ULog: the file is damaged \(pyulog reports"
        r" corruption\) and cut short, 41 byte\(s\) into a message at byte 259, with no"
        r" vehicle_global_position or"
        r" vehicle_local_position before the cut$",
    ):
        read_log(early)
    late = tmp_path / "late.ulg"
    late.write_bytes(data[:-1])
    log = read_log(late)
    assert log.skipped == 1 and log.skipped_bytes == len(data) - 1 - _last_message(data)
    assert len(log.vehicles[3].t) == 101


def _last_message(data: bytes) -> int:
    """Where a ULog's last message starts (walking the (size, type) headers after the
    16-byte file header)."""
    at = last = 16
    while at + 3 <= len(data):
        last = at
        at += 3 + int.from_bytes(data[at : at + 2], "little")
    return last
