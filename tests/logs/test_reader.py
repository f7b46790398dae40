"""The log reader: synthetic MAVProxy-style logs with known contents, logs recorded from the
mock by pymavlink and by the mock itself, and damaged files."""

from __future__ import annotations

import math
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import TelemetryError
from apf_mav.logs.reader import TelemetryLog, read_log
from apf_mav.logs.replay import summarise
from apf_mav.logs.tlog_reader import MAX_STRAY_RUN
from apf_mav.mavlink import decode_mode
from apf_mav.mavlink.ardupilot import COPTER_MODES as ARDUCOPTER_MODES
from apf_mav.mavlink.px4 import mode_name as px4_mode_name
from sitl_mock.testing import MockFleet
from sitl_mock.vehicle import VehicleConfig
from tests.logs.synth import (
    HOLD,
    LINE_DURATION,
    LINE_SPEED,
    OFFBOARD,
    ORIGIN,
    T0_USEC,
    TAKEOFF,
    WING_Y,
    TlogBuilder,
    decoded,
    line_log,
)

#: GLOBAL_POSITION_INT quantisation: 1e-7° is 1.1 cm north, 0.75 cm east here; 1 mm up.
QUANTUM = 0.012


@pytest.fixture
def line(tmp_path: Path) -> Path:
    return line_log().save(tmp_path / "line.tlog")


def _read(path: Path) -> TelemetryLog:
    return read_log(path, origin=ORIGIN)


# --- contents ------------------------------------------------------------------------------
def test_line_log_positions_times_velocities(line: Path) -> None:
    log = _read(line)
    assert sorted(log.vehicles) == [1, 2]  # the controller (245) sends no position
    assert log.skipped == 0 and log.skipped_bytes == 0
    lead, wing = log.vehicles[1], log.vehicles[2]
    assert len(lead.t) == len(wing.t) == 201
    np.testing.assert_allclose(lead.t, np.arange(201) / 10.0, atol=1e-6)
    x = LINE_SPEED * lead.t
    expected = np.column_stack([x, np.zeros_like(x), np.full_like(x, 10.0)])
    np.testing.assert_allclose(lead.position, expected, atol=QUANTUM)
    np.testing.assert_allclose(wing.position[:, 1], WING_Y, atol=QUANTUM)
    # Exactly what a correct reader recovers from the quantised integers.
    np.testing.assert_allclose(lead.position[57], decoded((LINE_SPEED * 5.7, 0.0, 10.0)), atol=1e-9)
    np.testing.assert_allclose(lead.velocity, np.tile([LINE_SPEED, 0.0, 0.0], (201, 1)))
    assert log.duration == pytest.approx(LINE_DURATION)
    assert log.format == "tlog" and log.origin_source == "mission"


def test_line_log_modes_setpoints_diagnostics(line: Path) -> None:
    log = _read(line)
    lead = log.vehicles[1]
    assert list(lead.mode[:10]) == ["OFFBOARD"] * 10
    assert list(lead.mode[10:]) == ["HOLD"] * 11
    assert lead.armed.all()
    assert list(lead.mode_at(np.array([-1.0, 9.99, 10.0]))) == ["", "OFFBOARD", "HOLD"]
    # Setpoints: NED on the wire, ENU here.
    np.testing.assert_allclose(lead.setpoint_velocity, np.tile([LINE_SPEED, 0, 0], (201, 1)))
    assert set(lead.setpoint_type_mask) == {0x9C7}
    # DEBUG_VECT "apf1" of the controller belongs to system 1; "min_sep" to the fleet.
    np.testing.assert_allclose(lead.diagnostics["apf"].values[:, 0], 40.0 - LINE_SPEED * lead.t)
    assert set(log.diagnostics) == {"min_sep"}
    np.testing.assert_allclose(log.diagnostics["min_sep"].values, 4.5)
    assert log.vehicles[2].diagnostics["apf"].values[0, 0] == pytest.approx(0.5)


def test_origin_without_a_mission_is_the_lowest_systems_home(line: Path) -> None:
    log = read_log(line)
    assert log.origin_source == "first HOME_POSITION of system 1"
    assert log.origin is not None
    np.testing.assert_allclose(log.origin, decoded_home(), atol=1e-7)
    np.testing.assert_allclose(log.vehicles[1].position[0], [0, 0, 10], atol=QUANTUM)


def decoded_home() -> tuple[float, float, float]:
    from tests.logs.synth import geodetic

    lat, lon, alt = geodetic((0.0, 0.0, 0.0))
    return (lat / 1e7, lon / 1e7, alt / 1e3)


def test_origin_falls_back_to_the_first_position(tmp_path: Path) -> None:
    b = TlogBuilder()
    b.position(0.0, 3, (5.0, 6.0, 7.0), (0, 0, 0))
    b.position(1.0, 3, (6.0, 6.0, 7.0), (1, 0, 0))
    b.position(0.5, 7, (0.0, 0.0, 0.0), (0, 0, 0))
    log = read_log(b.save(tmp_path / "p.tlog"))
    assert log.origin_source == "first GLOBAL_POSITION_INT of system 3"
    np.testing.assert_allclose(log.vehicles[3].position[1], [1.0, 0.0, 0.0], atol=QUANTUM)
    np.testing.assert_allclose(log.vehicles[7].position[0], [-5.0, -6.0, -7.0], atol=0.02)


def test_mavlink1_frames_and_other_dialects_are_read(tmp_path: Path) -> None:
    """QGroundControl may log MAVLink 1 frames; unknown message ids are kept, not fatal."""
    enc = mavlink.MAVLink(None, srcSystem=4, srcComponent=1)
    enc.WIRE_PROTOCOL_VERSION = "1.0"
    recs = []
    for k in range(5):
        lat, lon, alt = (473977420 + k * 100, 85455940, 500000)
        msg = mavlink.MAVLink_global_position_int_message(k, lat, lon, alt, 0, 0, 0, 0, 0)
        recs.append(struct.pack(">Q", T0_USEC + k * 100_000) + msg.pack(enc, force_mavlink1=True))
    # A MAVLink 2 frame of a message id no dialect here knows (0xFFFF00), CRC unknowable.
    unknown = bytes([0xFD, 2, 0, 0, 0, 4, 1, 0x00, 0xFF, 0xFF, 7, 7, 0x12, 0x34])
    recs.insert(2, struct.pack(">Q", T0_USEC + 150_000) + unknown)
    path = tmp_path / "v1.tlog"
    path.write_bytes(b"".join(recs))
    log = read_log(path)
    assert log.skipped == 0 and log.records == 6
    assert len(log.vehicles[4].t) == 5
    # 100e-7 degrees of latitude is 1.11 m north per record.
    assert np.diff(log.vehicles[4].position[:, 1]) == pytest.approx(1.112, abs=0.002)


# --- modes -----------------------------------------------------------------------------------
def test_px4_modes() -> None:
    assert px4_mode_name(OFFBOARD) == "OFFBOARD"
    assert px4_mode_name(HOLD) == "HOLD"
    assert px4_mode_name(TAKEOFF) == "TAKEOFF"
    assert px4_mode_name((4 << 16) | (6 << 24)) == "LAND"
    assert px4_mode_name((4 << 16) | (5 << 24)) == "RTL"
    assert px4_mode_name((4 << 16) | (4 << 24)) == "MISSION"
    assert px4_mode_name(3 << 16) == "POSCTL"
    assert px4_mode_name((3 << 16) | (1 << 24)) == "ORBIT"
    assert px4_mode_name(7 << 16) == "STABILIZED"
    assert px4_mode_name(99 << 16) == "PX4(99.0)"


def test_ardupilot_and_other_modes() -> None:
    ardupilot, px4, generic = 3, 12, 0
    assert decode_mode(ardupilot, 1 | 128, 4) == "GUIDED"
    assert decode_mode(ardupilot, 1, 6) == "RTL"
    assert decode_mode(ardupilot, 1, 21) == "SMART_RTL"
    assert ARDUCOPTER_MODES[9] == "LAND"
    assert decode_mode(px4, 1, OFFBOARD) == "OFFBOARD"
    assert decode_mode(px4, 0, OFFBOARD) == "BASE(0)"  # no custom mode in use
    assert decode_mode(generic, 1, 5) == "MODE(5)"


def test_heartbeats_of_a_gcs_on_the_same_id_are_not_the_vehicles(tmp_path: Path) -> None:
    b = TlogBuilder()
    b.position(0.0, 1, (0, 0, 0), (0, 0, 0))
    b.heartbeat(0.0, 1, OFFBOARD, True)
    gcs = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )
    b.add(0.5, gcs, 1, 190)
    log = read_log(b.save(tmp_path / "g.tlog"))
    assert list(log.vehicles[1].mode) == ["OFFBOARD"]


# --- damage ----------------------------------------------------------------------------------
def test_truncated_last_record_is_skipped_and_counted(tmp_path: Path) -> None:
    b = line_log()
    data = b.bytes()
    path = tmp_path / "cut.tlog"
    path.write_bytes(data[:-7])
    log = _read(path)
    full = _read(_save(tmp_path / "full.tlog", data))
    assert log.skipped == 1
    assert log.records == full.records - 1
    assert log.skipped_bytes == len(b.records[-1]) - 7
    # The last record is a DEBUG_VECT: every position is still there.
    assert len(log.vehicles[1].t) == len(full.vehicles[1].t)


def _save(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_garbage_in_the_middle_is_skipped_counted_and_the_rest_kept(tmp_path: Path) -> None:
    b = line_log()
    rng = np.random.default_rng(1234)
    recs = list(b.records)
    cut = len(recs) // 2
    garbage = rng.integers(0, 256, 1000, dtype=np.uint8).tobytes()
    # Also a record damaged in place (a flipped payload byte: its CRC fails).
    hit = bytearray(recs[cut + 20])
    hit[20] ^= 0xFF
    recs[cut + 20] = bytes(hit)
    data = b"".join(recs[:cut]) + garbage + b"".join(recs[cut:])
    log = _read(_save(tmp_path / "garbage.tlog", data))
    assert log.records == len(recs) - 1
    assert log.skipped == 2  # one run of garbage, one record with a bad CRC
    assert log.skipped_bytes == len(garbage) + len(recs[cut + 20])
    full = _read(_save(tmp_path / "full.tlog", b"".join(b.records)))
    n_lost = sum(len(full.vehicles[s].t) - len(log.vehicles[s].t) for s in (1, 2))
    assert n_lost <= 1


def test_random_bytes_everywhere_never_raise_anything_but_telemetry_error(tmp_path: Path) -> None:
    rng = np.random.default_rng(1234)
    data = bytearray(line_log().bytes())
    for _ in range(40):
        pos = int(rng.integers(0, len(data)))
        data[pos] = int(rng.integers(0, 256))
    log = _read(_save(tmp_path / "noisy.tlog", bytes(data)))
    assert 0 < log.skipped <= 80
    assert log.records > 1000
    assert len(log.vehicles[1].t) > 150


def test_empty_file(tmp_path: Path) -> None:
    path = _save(tmp_path / "empty.tlog", b"")
    with pytest.raises(TelemetryError, match="empty file") as err:
        read_log(path)
    assert str(err.value) == f"{path}: empty file"


def test_not_a_tlog(tmp_path: Path) -> None:
    text = _save(tmp_path / "notes.tlog", b"version: 1\nname: not a log\n" * 200)
    with pytest.raises(
        TelemetryError, match=r"not a MAVLink \.tlog: no valid record in 5400 bytes"
    ):
        read_log(text)
    rng = np.random.default_rng(1234)
    noise = _save(tmp_path / "noise.bin", rng.integers(0, 256, 100_000, dtype=np.uint8).tobytes())
    with pytest.raises(TelemetryError, match=r"not a MAVLink \.tlog"):
        read_log(noise)


def test_a_raw_mavlink_stream_without_timestamps_is_not_a_tlog(tmp_path: Path) -> None:
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    raw = b"".join(
        enc.global_position_int_encode(k, 1, 2, 3, 4, 5, 6, 7, 8).pack(enc) for k in range(50)
    )
    with pytest.raises(TelemetryError, match=r"not a MAVLink \.tlog"):
        read_log(_save(tmp_path / "raw.bin", raw))


def test_missing_file_and_a_log_without_positions(tmp_path: Path) -> None:
    with pytest.raises(TelemetryError, match=r"nope\.tlog: no such file$"):
        read_log(tmp_path / "nope.tlog")
    b = TlogBuilder()
    for k in range(3):
        b.heartbeat(float(k), 1, HOLD, False)
    with pytest.raises(TelemetryError, match="no vehicle positions"):
        read_log(b.save(tmp_path / "hb.tlog"))


# --- logs recorded from the mock -------------------------------------------------------------
class Recorder:
    """A pymavlink client that logs every message it receives as MAVProxy does:
    ``struct.pack(">Q", usec) + msg.get_msgbuf()`` (mavutil's own ``setup_logfile`` does the
    same, but its UDP links never call it)."""

    def __init__(self, conn: mavutil.mavfile, path: Path) -> None:
        self.conn = conn
        self.fh = path.open("wb")

    def recv(self, timeout: float) -> Any:
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self.fh.write(struct.pack(">Q", time.time_ns() // 1000) + m.get_msgbuf())
        return m

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.recv(0.05)

    def command(self, command: int, *params: float, timeout: float = 5.0) -> None:
        """COMMAND_LONG to system 1 until its COMMAND_ACK says ACCEPTED."""
        p = [*params, *([0.0] * (7 - len(params)))]
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.conn.mav.command_long_send(1, 1, command, 0, *p)
            wait = time.monotonic() + 0.3
            while time.monotonic() < wait:
                m = self.recv(0.05)
                if m is not None and m.get_type() == "COMMAND_ACK" and m.command == command:
                    if m.result == 0:
                        return
                    break
        raise AssertionError(f"command {command} not accepted within {timeout} s")

    def close(self) -> None:
        self.conn.close()
        self.fh.close()


def test_pymavlink_recording_of_a_mock_take_off(tmp_path: Path) -> None:
    """A pymavlink client records what a mock vehicle sends (MAVProxy's format) while it
    arms it and takes off to MIS_TAKEOFF_ALT = 5 m; the mock records its own .tlog too.
    The reader sees the vehicle at its home, then 5 m up, in TAKEOFF then HOLD, and agrees
    with the mock's own account of the distance flown."""
    recorded = tmp_path / "mavutil.tlog"
    own = tmp_path / "mock.tlog"
    with MockFleet.start(1, config=VehicleConfig.fast(), tlog=own) as fleet:
        fleet.wait_ready()
        conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{fleet.base_port}", source_system=245, source_component=191
        )
        rec = Recorder(conn, recorded)
        try:
            end = time.monotonic() + 5.0
            while not fleet.state(1).healthy and time.monotonic() < end:
                rec.recv(0.05)
            rec.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            nan = math.nan
            rec.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
            end = time.monotonic() + 10.0
            while time.monotonic() < end:
                s = fleet.state(1)
                if s.mode.name == "HOLD" and s.in_air and abs(s.world_enu[2] - 5.0) < 0.02:
                    break
                rec.recv(0.05)
            rec.pump(1.0)  # a second of hover
            snap = fleet.state(1)
        finally:
            rec.close()
    for path in (recorded, own):
        log = read_log(path)
        assert log.skipped == 0
        v = log.vehicles[1]
        np.testing.assert_allclose(v.position[0], [0, 0, 0], atol=QUANTUM)
        np.testing.assert_allclose(v.position[-1], [0, 0, 5.0], atol=0.05)
        assert "TAKEOFF" in set(v.mode) and v.mode[-1] == "HOLD"
        assert v.armed[-1]
        assert v.landed_state[-1] == 2  # IN_AIR
        # Climbing 5 m at MPC_TKO_SPEED 5 m/s: the path is the climb (sampled at 10 Hz).
        up = v.airborne_at(v.t)
        climb = np.linalg.norm(np.diff(v.position, axis=0), axis=1)[up[:-1]].sum()
        assert climb == pytest.approx(snap.distance, abs=0.15)
        assert climb == pytest.approx(5.0, abs=0.3)
        assert np.linalg.norm(v.velocity, axis=1).max() <= 5.0 + 0.3
    # The mock's log also holds what the client sent (its arm and take-off commands), but
    # the client reports no position: it is no vehicle.
    assert 245 not in read_log(own).vehicles


def test_clock_jumps_are_not_damage(tmp_path: Path) -> None:
    """A companion computer that sets its clock mid-flight (2 days forward, then an hour
    back): every record is still read, none skipped."""
    recs = line_log().records
    third = len(recs) // 3

    def shifted(rec: bytes, by_us: int) -> bytes:
        (usec,) = struct.unpack(">Q", rec[:8])
        return struct.pack(">Q", usec + by_us) + rec[8:]

    day = 86_400_000_000
    data = b"".join(
        [
            *recs[:third],
            *(shifted(r, 2 * day) for r in recs[third : 2 * third]),
            *(shifted(r, 2 * day - 3_600_000_000) for r in recs[2 * third :]),
        ]
    )
    log = _read(_save(tmp_path / "jumps.tlog", data))
    assert log.skipped == 0 and log.records == len(recs)
    # ... and the flight is still 20 s long: the steps are taken out of the times, one
    # record interval (0.1 s) each at most.
    assert log.clock_steps == 2
    assert log.duration == pytest.approx(LINE_DURATION, abs=0.25)
    lead = log.vehicles[1]
    assert len(lead.t) == 201 and (np.diff(lead.t) > 0).all()
    assert lead.t[-1] == pytest.approx(LINE_DURATION, abs=0.25)


def _retimed(recs: list[bytes], i: int, by_us: int) -> list[bytes]:
    """``recs`` with record ``i``'s timestamp moved by ``by_us`` (a flipped bit)."""
    (usec,) = struct.unpack(">Q", recs[i][:8])
    return [*recs[:i], struct.pack(">Q", usec + by_us) + recs[i][8:], *recs[i + 1 :]]


def _lead_positions(recs: list[bytes]) -> list[int]:
    """Indices of the GLOBAL_POSITION_INT records of system 1 (MAVLink 2: id at byte 7)."""
    return [i for i, r in enumerate(recs) if r[8] == 0xFD and r[15] == 33 and r[13] == 1]


@pytest.mark.parametrize(
    ("where", "by_s"),
    [
        ("middle", 47_000.0),  # within MAX_GAP_S of its neighbours: taken before
        ("middle", float(1 << 35) / 1e6),  # bit 35: 34,360 s
        ("first", -47_000.0),  # the first record judges nothing before it
        ("last", 47_000.0),
        ("middle", -134.0),  # more than MAX_BACKSTEP_S back: always skipped
    ],
)
def test_a_stray_timestamp_is_damage(tmp_path: Path, where: str, by_s: float) -> None:
    """One record's timestamp far from both of its neighbours' (a flipped bit) is skipped
    and counted: the flight stays 20 s long, the lead's path 40 m. Before, a record
    47,000 s ahead made a 47,018 s flight of it."""
    recs = line_log().records
    i = {"first": 0, "last": len(recs) - 1, "middle": _lead_positions(recs)[180]}[where]
    log = _read(_save(tmp_path / "stray.tlog", b"".join(_retimed(recs, i, round(by_s * 1e6)))))
    assert log.skipped == 1 and log.skipped_bytes == len(recs[i])
    assert log.records == len(recs) - 1 and log.clock_steps == 0
    assert log.duration == pytest.approx(LINE_DURATION)
    lead = log.vehicles[1]
    assert lead.t[0] == pytest.approx(0.0) and lead.t[-1] == pytest.approx(LINE_DURATION)
    path = np.linalg.norm(np.diff(lead.position, axis=0), axis=1).sum()
    assert path == pytest.approx(LINE_SPEED * LINE_DURATION, abs=0.05)


@pytest.mark.parametrize(
    ("run", "by_s"),
    [
        (2, 47_000.0),  # within MAX_GAP_S of the records around them: taken before
        (3, float(1 << 35) / 1e6),
        (MAX_STRAY_RUN, 47_000.0),
        (2, -134.0),  # more than MAX_BACKSTEP_S back
    ],
)
def test_neighbouring_stray_timestamps_are_damage(tmp_path: Path, run: int, by_s: float) -> None:
    """A run of neighbouring records whose timestamps stand out together from the records
    either side (flipped bits in each) is skipped and counted: before, two records 47,000 s
    ahead made a 47,018 s flight of it."""
    recs = line_log().records
    i = _lead_positions(recs)[180]
    for k in range(i, i + run):
        recs = _retimed(recs, k, round(by_s * 1e6))
    log = _read(_save(tmp_path / "strays.tlog", b"".join(recs)))
    assert log.skipped == run and log.records == len(recs) - run and log.clock_steps == 0
    assert log.duration == pytest.approx(LINE_DURATION)
    path = np.linalg.norm(np.diff(log.vehicles[1].position, axis=0), axis=1).sum()
    assert path == pytest.approx(LINE_SPEED * LINE_DURATION, abs=0.2)


def test_a_longer_run_is_the_clock_set_and_back(tmp_path: Path) -> None:
    """More than MAX_STRAY_RUN records ahead and then back: the clock was set twice, not
    damage; every record is read and the steps are taken out of the times."""
    recs = line_log().records
    i = _lead_positions(recs)[100]
    for k in range(i, i + MAX_STRAY_RUN + 1):
        recs = _retimed(recs, k, round(2 * 86_400e6))
    log = _read(_save(tmp_path / "set.tlog", b"".join(recs)))
    assert log.skipped == 0 and log.clock_steps == 2
    assert log.duration == pytest.approx(LINE_DURATION, abs=0.25)


def _local(t: float, x: float, vx: float = 0.5) -> Any:
    return mavlink.MAVLink_local_position_ned_message(round(t * 1000), x, 0.0, -10.0, vx, 0, 0)


def test_positions_with_nan_or_inf_are_damage(tmp_path: Path) -> None:
    """A LOCAL_POSITION_NED with a NaN or infinite field, a GLOBAL_POSITION_INT beyond
    ±90° of latitude: no position, skipped and counted with the other damage (before: a
    path of nan m, a top speed of inf m/s, a path of 24,765 km)."""
    b = TlogBuilder()
    for k in range(50):
        t = k / 10
        bad = {10: (math.nan, 0.5), 20: (math.inf, 0.5), 30: (0.5 * k, math.nan)}
        x, vx = bad.get(k, (0.5 * k, 0.5))
        b.add(t, _local(t, x, vx), 1)
        b.position(t, 2, (0.5 * k, 0.0, 10.0), (0.5, 0.0, 0.0))
    wrecked = mavlink.MAVLink_global_position_int_message(
        1, 2_000_000_000, 85455940, 488000, 0, 0, 0, 0, 0
    )  # 200° of latitude
    b.add(2.55, wrecked, 2)
    log = _read(b.save(tmp_path / "nan.tlog"))
    assert log.skipped == 4 and log.records == 100 - 3
    assert log.skipped_bytes == sum(
        len(r) for r in (b.records[20], b.records[40], b.records[60], b.records[-1])
    )
    for sid in (1, 2):
        v = log.vehicles[sid]
        assert np.isfinite(v.position).all() and np.isfinite(v.velocity).all()
    assert len(log.vehicles[1].t) == 47 and len(log.vehicles[2].t) == 50
    s = {v.system_id: v for v in summarise(log).vehicles}
    assert s[1].path_length == pytest.approx(24.5) and s[1].max_speed == pytest.approx(0.5)
    assert s[2].path_length == pytest.approx(24.5, abs=0.05)


def test_a_vehicle_whose_positions_are_all_nan_is_no_vehicle(tmp_path: Path) -> None:
    """A system whose every position is NaN is no vehicle, as one that sends none; a log
    with no other is the error naming it."""
    b = line_log()
    for k in range(10):
        b.add(k / 10, _local(k / 10, math.nan), 3)
    log = _read(b.save(tmp_path / "plus.tlog"))
    assert sorted(log.vehicles) == [1, 2] and log.skipped == 10
    only = TlogBuilder()
    for k in range(10):
        only.add(k / 10, _local(k / 10, math.nan), 3)
        only.heartbeat(k / 10, 3, HOLD, False)
    with pytest.raises(TelemetryError, match=r"no vehicle positions in the log: the 10 "
                       r"LOCAL_POSITION_NED or GLOBAL_POSITION_INT record\(s\) of system\(s\) 3 "
                       r"hold no position \(NaN or infinite"):  # fmt: skip
        read_log(only.save(tmp_path / "only.tlog"))
    alone = TlogBuilder()  # nothing but bad positions: the same error, not "not a .tlog"
    alone.add(0.0, _local(0.0, math.inf), 4)
    with pytest.raises(TelemetryError, match=r"record\(s\) of system\(s\) 4 hold no position"):
        read_log(alone.save(tmp_path / "alone.tlog"))


def test_signed_mavlink2_packets(tmp_path: Path) -> None:
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.signing.secret_key = bytes(range(32))
    enc.signing.link_id = 1
    enc.signing.sign_outgoing = True
    recs = []
    for k in range(4):
        msg = mavlink.MAVLink_global_position_int_message(
            k, 473977420, 85455940, 488000, 0, 0, 0, 0, 0
        )
        packet = msg.pack(enc)
        assert packet[2] & 1  # MAVLINK_IFLAG_SIGNED: 13 more bytes
        recs.append(struct.pack(">Q", T0_USEC + k * 100_000) + packet)
    log = read_log(_save(tmp_path / "signed.tlog", b"".join(recs)))
    assert log.skipped == 0 and len(log.vehicles[1].t) == 4


def test_a_vehicle_with_local_positions_only(tmp_path: Path) -> None:
    """LOCAL_POSITION_NED is relative to the vehicle's own EKF origin: placed in the
    log's frame through its GPS_GLOBAL_ORIGIN, or through its HOME_POSITION (whose x, y, z
    are the home in that local frame); with neither, or a home whose place in the local
    frame is unknown (nan, as an autopilot sends before its estimate), it stays in its local
    frame."""
    from tests.logs.synth import geodetic

    b = TlogBuilder()
    lat, lon, alt = geodetic((10.0, 20.0, 0.0))
    b.add(0.0, mavlink.MAVLink_gps_global_origin_message(lat, lon, alt, 0), 5)
    b.add(0.1, mavlink.MAVLink_local_position_ned_message(0, 1.0, 2.0, -3.0, 0.5, 0, 0), 5)
    lat, lon, alt = geodetic((-5.0, 0.0, 0.0))
    home = mavlink.MAVLink_home_position_message(
        lat, lon, alt, 4.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0
    )  # the home is 4 m north of this vehicle's local origin
    b.add(0.0, home, 6)
    b.add(0.1, mavlink.MAVLink_local_position_ned_message(0, 4.0, 1.0, -2.0, 0, 0, 0), 6)
    b.add(0.1, mavlink.MAVLink_local_position_ned_message(0, 7.0, 7.0, -7.0, 0, 0, 0), 7)
    nan = float("nan")
    unplaced = mavlink.MAVLink_home_position_message(
        lat, lon, alt, nan, nan, nan, [1, 0, 0, 0], 0, 0, 0, 0
    )
    b.add(0.0, unplaced, 8)
    b.add(0.1, mavlink.MAVLink_local_position_ned_message(0, 1.0, 4.0, -2.0, 0, 0, 0), 8)
    log = _read(b.save(tmp_path / "local.tlog"))
    v5, v6, v7, v8 = (log.vehicles[s] for s in (5, 6, 7, 8))
    assert v5.frame == v6.frame == "enu" and v7.frame == v8.frame == "local"
    np.testing.assert_allclose(v8.position[0], [4.0, 1.0, 2.0])
    np.testing.assert_allclose(v5.position[0], [12.0, 21.0, 3.0], atol=QUANTUM)
    np.testing.assert_allclose(v5.velocity[0], [0.0, 0.5, 0.0])
    np.testing.assert_allclose(v6.position[0], [-4.0, 0.0, 2.0], atol=QUANTUM)
    np.testing.assert_allclose(v7.position[0], [7.0, 7.0, 7.0])


def test_origin_comes_from_the_next_system_when_the_lowest_has_local_positions_only(
    tmp_path: Path,
) -> None:
    """System 1 sends LOCAL_POSITION_NED only: the frame is anchored on system 2's fix."""
    import struct

    from pymavlink.dialects.v20 import common as mav

    from apf_mav.logs.reader import read_tlog

    out = bytearray()
    e1 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    e2 = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    for k in range(5):
        t = 1_700_000_000_000_000 + k * 100_000
        local = mav.MAVLink_local_position_ned_message(k * 100, 1.0, 2.0, -3.0, 0, 0, 0)
        out += struct.pack(">Q", t) + local.pack(e1)
        fix = mav.MAVLink_global_position_int_message(
            k * 100, 473977420, 85455940, 488000, 5000, 0, 0, 0, 0
        )
        out += struct.pack(">Q", t + 1) + fix.pack(e2)
    path = tmp_path / "mixed.tlog"
    path.write_bytes(bytes(out))
    log = read_tlog(path)
    assert log.origin_source == "first GLOBAL_POSITION_INT of system 2"
    assert {k: v.frame for k, v in log.vehicles.items()} == {1: "local", 2: "enu"}
    np.testing.assert_allclose(log.vehicles[2].position[0], [0.0, 0.0, 0.0], atol=1e-6)


def _no_fix_then_fix(tmp_path: Path, fixes: int) -> Path:
    """System 1's GLOBAL_POSITION_INT at lat = lon = 0 (no GPS lock) for five records, then
    ``fixes`` records with a fix."""
    out = bytearray()
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for k in range(5 + fixes):
        t = 1_700_000_000_000_000 + k * 100_000
        lat, lon = (0, 0) if k < 5 else (473977420, 85455940)
        fix = mavlink.MAVLink_global_position_int_message(k * 100, lat, lon, 488000, 0, 0, 0, 0, 0)
        out += struct.pack(">Q", t) + fix.pack(enc)
    path = tmp_path / "nofix.tlog"
    path.write_bytes(bytes(out))
    return path


def test_positions_without_a_fix_are_no_positions(tmp_path: Path) -> None:
    """lat = lon = 0 is an autopilot without a GPS lock: its records are left out, not
    placed at (0°, 0°), thousands of kilometres from the origin."""
    log = read_log(_no_fix_then_fix(tmp_path, fixes=3))
    assert len(log.vehicles[1].position) == 3
    np.testing.assert_allclose(log.vehicles[1].position, 0.0, atol=1e-6)


def test_a_log_that_never_has_a_fix_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(TelemetryError, match=r"system\(s\) 1 never has a fix"):
        read_log(_no_fix_then_fix(tmp_path, fixes=0))
