"""The MAVLink face of one vehicle: a UDP socket, the PX4 telemetry streams, commands.

MAVLink 2, system id = the vehicle's, component 1 (autopilot). The vehicle with system id s
sends to ``127.0.0.1:base_port + s - 1`` from an ephemeral port and answers whoever talks to
it there, exactly like PX4 SITL's offboard link.

Every datagram is split into frames by hand (v1 0xFE / v2 0xFD start bytes, length, optional
signature) and each frame is decoded with pymavlink inside ``try``: a bad CRC, a truncated
frame, an unknown message id or plain garbage is counted and dropped, never raised. The
parser holds no state across datagrams, so a mutated datagram cannot corrupt the next one.
"""

from __future__ import annotations

import math
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.dynamics import attitude
from sitl_mock.faults import VehicleFaults
from sitl_mock.vehicle import PARAM_INT32, Result, Vehicle

__all__ = ["DEFAULT_RATES_HZ", "LinkStats", "TlogWriter", "VehicleLink", "split_frames"]

M = mavlink
#: Default stream rates (Hz). PX4's "normal" link rates, with positions at ~10 Hz and
#: EXTENDED_SYS_STATE at the onboard link's 5 Hz (the only source of landed state), as
#: DESIGN.md §5 measured MAVSDK to need. SET_MESSAGE_INTERVAL changes them.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_ALTITUDE: 1.0,
}
#: Receive buffer asked for (the kernel caps it at net.core.rmem_max): bursts from many
#: clients must not be lost before the loop reads them.
RCVBUF = 1 << 20
#: The fastest any stream may be set to (Hz).
MAX_RATE_HZ = 200.0

_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_AHRS
)
_GPS = M.MAV_SYS_STATUS_SENSOR_GPS
_BATTERY = M.MAV_SYS_STATUS_SENSOR_BATTERY
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
_PRESENT = _SENSORS | _GPS | _BATTERY | _PREARM
_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
#: PX4 v1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL.
_FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255

_CMD_REQUEST_MESSAGE = 512
_CMD_SET_MESSAGE_INTERVAL = 511
_CMD_GET_MESSAGE_INTERVAL = 510
_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
_V1_HEADER = 6
_V2_HEADER = 10
_SIGNATURE_LEN = 13


@dataclass
class LinkStats:
    """Packet counters of one vehicle's link."""

    rx_datagrams: int = 0
    """UDP datagrams read from the socket."""
    rx_packets: int = 0
    """Frames decoded and accepted."""
    rx_malformed: int = 0
    """Frames with a bad CRC or payload, and runs of bytes that frame nothing."""
    rx_unknown: int = 0
    """Frames with a message id outside the dialect."""
    rx_other_target: int = 0
    """Messages for another system or component (ignored, as PX4 does)."""
    rx_unhandled: int = 0
    """Valid messages the mock has no use for."""
    rx_fault_dropped: int = 0
    """Datagrams lost to injected link faults."""
    tx_packets: int = 0
    tx_fault_dropped: int = 0
    tx_errors: int = 0
    by_msgid: dict[int, int] = field(default_factory=dict)

    @property
    def dropped(self) -> int:
        """Incoming packets counted and dropped (malformed, unknown, other target)."""
        return self.rx_malformed + self.rx_unknown + self.rx_other_target

    def as_dict(self) -> dict[str, int]:
        return {
            "rx_datagrams": self.rx_datagrams,
            "rx_packets": self.rx_packets,
            "rx_malformed": self.rx_malformed,
            "rx_unknown": self.rx_unknown,
            "rx_other_target": self.rx_other_target,
            "rx_unhandled": self.rx_unhandled,
            "rx_fault_dropped": self.rx_fault_dropped,
            "tx_packets": self.tx_packets,
            "tx_fault_dropped": self.tx_fault_dropped,
            "tx_errors": self.tx_errors,
            "dropped": self.dropped,
        }


class TlogWriter:
    """A MAVProxy-format .tlog: 8-byte big-endian µs timestamp + raw packet, per packet."""

    def __init__(self, path: str) -> None:
        self._f: BinaryIO | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._ts = struct.Struct(">Q")

    def write(self, usec: int, packet: bytes) -> None:
        if self._f is not None:
            self._f.write(self._ts.pack(usec) + packet)

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def split_frames(data: bytes) -> tuple[list[bytes], int]:
    """Split a datagram into candidate MAVLink frames.

    Returns the frames and the number of junk runs (bytes before a start byte, or a frame cut
    short by the datagram's end). CRCs are checked later, by the decoder.
    """
    frames: list[bytes] = []
    junk = 0
    i, n = 0, len(data)
    while i < n:
        b = data[i]
        if b == 0xFD:
            if i + 2 >= n:
                junk += 1
                break
            length = data[i + 1]
            flen = _V2_HEADER + length + 2 + (_SIGNATURE_LEN if data[i + 2] & 1 else 0)
        elif b == 0xFE:
            if i + 1 >= n:
                junk += 1
                break
            flen = _V1_HEADER + data[i + 1] + 2
        else:
            j = i + 1
            while j < n and data[j] not in (0xFD, 0xFE):
                j += 1
            junk += 1
            i = j
            continue
        if i + flen > n:
            junk += 1
            break
        frames.append(data[i : i + flen])
        i += flen
    return frames, junk


def _param_id(name: str) -> bytes:
    return name.encode("ascii")


def _encode_param(value: float, ptype: int) -> float:
    """PX4 sends ints bytewise inside the float field (PARAM_ENCODE_BYTEWISE)."""
    if ptype == PARAM_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def _decode_param(value: float, ptype: int) -> float:
    if ptype == PARAM_INT32:
        try:
            return float(struct.unpack("<i", struct.pack("<f", value))[0])
        except (OverflowError, struct.error):
            return math.nan
    return float(value)


class VehicleLink:
    """One vehicle's UDP endpoint.

    Parameters
    ----------
    vehicle : the vehicle it speaks for.
    dest : (host, port) the client listens on.
    faults : the vehicle's fault knobs (link loss, drop probability).
    clock : fleet time in seconds (for fault windows).
    wall_usec : wall-clock µs (for the tlog).
    tlog : shared writer, or None.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        dest: tuple[str, int],
        faults: VehicleFaults,
        clock: Callable[[], float],
        wall_usec: Callable[[], int],
        tlog: TlogWriter | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.dest = dest
        self.faults = faults
        self._clock = clock
        self._wall_usec = wall_usec
        self.tlog = tlog
        self.stats = LinkStats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            self.sock.bind(("127.0.0.1", 0))
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise
        self.address: tuple[str, int] = self.sock.getsockname()
        self.mav = mavlink.MAVLink(None, srcSystem=vehicle.system_id, srcComponent=1)
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.intervals: dict[int, float] = {k: 1.0 / v for k, v in DEFAULT_RATES_HZ.items()}
        self._due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._next_due = 0.0
        self._sent_state: tuple[bool, int] | None = None
        self._sent_landed: int | None = None
        self._param_names = sorted(vehicle.param_types)
        self.on_rates_changed: Callable[[], None] | None = None
        self._handlers: dict[int, Callable[[Any, float], None]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_sp_local,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_sp_global,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_read,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_list,
            M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
        }
        self._targeted = {
            M.MAVLINK_MSG_ID_COMMAND_LONG,
            M.MAVLINK_MSG_ID_COMMAND_INT,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
            M.MAVLINK_MSG_ID_PARAM_SET,
            M.MAVLINK_MSG_ID_SET_MODE,
        }

    # ------------------------------------------------------------------ lifecycle
    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ output
    def send(self, msg: Any) -> None:
        """Pack and send one message (unless a fault eats it)."""
        if self.faults.drop(self._clock()):
            self.stats.tx_fault_dropped += 1
            return
        mav = self.mav
        buf: bytes = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        try:
            self.sock.sendto(buf, self.dest)
        except OSError:
            self.stats.tx_errors += 1
            return
        self.stats.tx_packets += 1
        if self.tlog is not None:
            self.tlog.write(self._wall_usec(), buf)

    def statustext(self, severity: int, text: str) -> None:
        self.send(self.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    def _heartbeat(self) -> Any:
        v = self.vehicle
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
        if v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if not v.healthy:
            status = M.MAV_STATE_UNINIT
        elif v.battery_critical():
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, v.custom_mode, status
        )

    def _sys_status(self) -> Any:
        v = self.vehicle
        health = 0
        if v.healthy:
            health |= _SENSORS | _BATTERY
            if v.gps_ok:
                health |= _GPS
        if v.armable():  # deny_arming refuses the command, not the checks
            health |= _PREARM
        if v.battery_critical():
            health &= ~_BATTERY
        level = v.battery
        return self.mav.sys_status_encode(
            _PRESENT,
            _PRESENT,
            health,
            200,
            int((14.0 + 2.8 * level) * 1000),
            1500 if v.armed else 50,
            int(level * 100),
            int(self.faults.drop_probability * 10000),
            0,
            0,
            0,
            0,
            0,
        )

    def _build(self, msgid: int) -> Any | None:
        """The message ``msgid`` as of now, or None where there is nothing to say."""
        v = self.vehicle
        mav = self.mav
        s = v.state
        boot_ms = int(v.t * 1000) & 0xFFFFFFFF
        if msgid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if not v.gps_ok:
                return None
            ned = v.reported_position()
            lat, lon, alt = v.geodetic(ned)
            hdg = int(math.degrees(s.yaw) * 100) % 36000
            return mav.global_position_int_encode(
                boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                round(-ned[2] * 1000),
                _cm(s.vel[0]),
                _cm(s.vel[1]),
                _cm(s.vel[2]),
                hdg,
            )
        if msgid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if not v.gps_ok:
                return None
            ned = v.reported_position()
            return mav.local_position_ned_encode(
                boot_ms, ned[0], ned[1], ned[2], s.vel[0], s.vel[1], s.vel[2]
            )
        if msgid == M.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch = attitude(s)
            return mav.attitude_encode(boot_ms, roll, pitch, s.yaw, 0.0, 0.0, s.yaw_rate)
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if msgid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self._sys_status()
        if msgid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(0, int(v.landed_state))
        if msgid == M.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = v.home
            return mav.home_position_encode(
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                int(v.t * 1e6),
            )
        if msgid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            level = v.battery
            cell = int((3.5 + 0.7 * level) * 1000)
            charge = (
                M.MAV_BATTERY_CHARGE_STATE_CRITICAL
                if level <= v.params["BAT_CRIT_THR"]
                else M.MAV_BATTERY_CHARGE_STATE_LOW
                if level <= v.params["BAT_LOW_THR"]
                else M.MAV_BATTERY_CHARGE_STATE_OK
            )
            return mav.battery_status_encode(
                0,
                M.MAV_BATTERY_FUNCTION_ALL,
                M.MAV_BATTERY_TYPE_LIPO,
                32767,
                [cell] * 4 + [65535] * 6,
                1500 if v.armed else 50,
                -1,
                -1,
                int(level * 100),
                int(level * v.config.battery_endurance),
                charge,
            )
        if msgid == M.MAVLINK_MSG_ID_ALTITUDE:
            h = -s.pos[2]
            return mav.altitude_encode(
                int(v.t * 1e6), v.home[2] + h, v.home[2] + h, h, h, math.nan, s.height()
            )
        if msgid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mav.autopilot_version_encode(
                _CAPABILITIES,
                _FLIGHT_SW_VERSION,
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                v.system_id,
            )
        return None

    def tick(self, now: float) -> None:
        """Send what is due at fleet time ``now`` and any state change since the last call."""
        self.flush_changes()
        if now < self._next_due:
            return
        nxt = math.inf
        for msgid, interval in self.intervals.items():
            due = self._due[msgid]
            if now >= due:
                msg = self._build(msgid)
                if msg is not None:
                    self.send(msg)
                due += interval
                if due <= now:
                    due = now + interval
                self._due[msgid] = due
            if due < nxt:
                nxt = due
        self._next_due = nxt

    def flush_changes(self) -> None:
        """A HEARTBEAT on every arm/mode change, EXTENDED_SYS_STATE on every landed change."""
        v = self.vehicle
        state = (v.armed, v.custom_mode)
        if state != self._sent_state:
            self._sent_state = state
            self.send(self._heartbeat())
        landed = int(v.landed_state)
        if landed != self._sent_landed:
            self._sent_landed = landed
            self.send(self.mav.extended_sys_state_encode(0, landed))
        if v.statustexts:
            for severity, text in v.statustexts:
                self.statustext(severity, text)
            v.statustexts.clear()

    # ------------------------------------------------------------------ input
    def on_readable(self) -> None:
        """Drain the socket."""
        while True:
            try:
                data, _addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.stats.rx_malformed += 1
                return
            self.handle_datagram(data)

    def handle_datagram(self, data: bytes) -> None:
        self.stats.rx_datagrams += 1
        now = self._clock()
        if self.faults.drop(now):
            self.stats.rx_fault_dropped += 1
            return
        frames, junk = split_frames(data)
        self.stats.rx_malformed += junk
        for frame in frames:
            self._handle_frame(frame, now)
        self.flush_changes()

    def _handle_frame(self, frame: bytes, now: float) -> None:
        st = self.stats
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16 if frame[0] == 253 else frame[5]
        if msgid not in mavlink.mavlink_map:
            st.rx_unknown += 1
            return
        try:
            msg = self._rx.decode(bytearray(frame))
        except Exception:  # pymavlink raises a zoo of errors on bad input
            st.rx_malformed += 1
            return
        if msg is None or msg.get_type() == "BAD_DATA":
            st.rx_malformed += 1
            return
        if msgid in self._targeted:
            tsys = msg.target_system
            tcomp = getattr(msg, "target_component", 0)
            if (tsys != 0 and tsys != self.vehicle.system_id) or tcomp not in (0, 1):
                st.rx_other_target += 1
                return
        st.rx_packets += 1
        st.by_msgid[msgid] = st.by_msgid.get(msgid, 0) + 1
        if self.tlog is not None:
            self.tlog.write(self._wall_usec(), frame)
        handler = self._handlers.get(msgid)
        if handler is None:
            st.rx_unhandled += 1
            return
        try:
            handler(msg, now)
        except Exception:  # a hostile but well-formed message must not stop the fleet
            st.rx_malformed += 1

    # ------------------------------------------------------------------ handlers
    def _on_heartbeat(self, msg: Any, now: float) -> None:
        if msg.get_srcSystem() != self.vehicle.system_id:
            self.vehicle.note_heartbeat_from_other()

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self.send(
            self.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _link_command(self, command: int, p: tuple[float, ...]) -> int | None:
        """Message-protocol commands; None when the vehicle should handle it."""
        if command == _CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(int(p[0]), p[1])
        if command == _CMD_GET_MESSAGE_INTERVAL:
            msgid = int(p[0])
            if msgid not in mavlink.mavlink_map:
                return int(Result.DENIED)
            iv = self.intervals.get(msgid)
            self.send(self.mav.message_interval_encode(msgid, -1 if iv is None else int(iv * 1e6)))
            return int(Result.ACCEPTED)
        if command == _CMD_REQUEST_MESSAGE:
            msgid = int(p[0]) if math.isfinite(p[0]) else -1
            if msgid == M.MAVLINK_MSG_ID_PARAM_VALUE:
                return int(Result.UNSUPPORTED)
            out = self._build(msgid)
            if out is None:
                return int(Result.UNSUPPORTED)
            self.send(out)
            return int(Result.ACCEPTED)
        if command == _CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self._build(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
            return int(Result.ACCEPTED)
        return None

    def set_message_interval(self, msgid: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL: -1 stops a stream, 0 restores its default rate."""
        if msgid not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
            return int(Result.DENIED)
        if interval_us < 0:
            self.intervals.pop(msgid, None)
            self._due.pop(msgid, None)
            return int(Result.ACCEPTED)
        if interval_us == 0:
            interval = 1.0 / DEFAULT_RATES_HZ[msgid]
        else:
            interval = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        self.intervals[msgid] = interval
        self._due[msgid] = self._clock()
        self._next_due = 0.0
        if self.on_rates_changed is not None:
            self.on_rates_changed()
        return int(Result.ACCEPTED)

    def max_rate(self) -> float:
        """The fastest stream rate of this link (Hz)."""
        return max((1.0 / i for i in self.intervals.values()), default=0.0)

    def _on_command(self, msg: Any, p: tuple[float, ...], is_int: bool) -> None:
        command = int(msg.command)
        result = self._link_command(command, p)
        if result is None:
            result = int(self.vehicle.command(command, p, is_int=is_int))
        self._ack(msg, command, result)

    def _on_command_long(self, msg: Any, now: float) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._on_command(msg, p, False)

    def _on_command_int(self, msg: Any, now: float) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._on_command(msg, p, True)

    def _on_sp_local(self, msg: Any, now: float) -> None:
        self.vehicle.set_position_target(
            msg.coordinate_frame,
            msg.type_mask,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
        )

    def _on_sp_global(self, msg: Any, now: float) -> None:
        v = self.vehicle
        frame = msg.coordinate_frame
        if frame not in (
            M.MAV_FRAME_GLOBAL_INT,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_FRAME_GLOBAL,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ):
            self.stats.rx_unhandled += 1
            return
        alt = msg.alt
        if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            alt += v.home[2]
        e, n, u = v.home_frame.from_geodetic(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt)
        v.set_position_target(
            1,
            msg.type_mask,
            (n, e, -u),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
        )

    def _param_value(self, name: str) -> Any:
        v = self.vehicle
        ptype = v.param_types[name]
        return self.mav.param_value_encode(
            _param_id(name),
            _encode_param(v.params[name], ptype),
            ptype,
            len(self._param_names),
            self._param_names.index(name),
        )

    def _on_param_read(self, msg: Any, now: float) -> None:
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        name = name.rstrip("\x00")
        if msg.param_index >= 0:
            if msg.param_index >= len(self._param_names):
                return
            name = self._param_names[msg.param_index]
        if name in self.vehicle.param_types:
            self.send(self._param_value(name))

    def _on_param_list(self, msg: Any, now: float) -> None:
        for name in self._param_names:
            self.send(self._param_value(name))

    def _on_param_set(self, msg: Any, now: float) -> None:
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        name = name.rstrip("\x00")
        v = self.vehicle
        if name not in v.param_types:
            return  # PX4 stays silent for unknown parameters
        value = _decode_param(msg.param_value, msg.param_type)
        if math.isfinite(value):
            v.set_param(name, value)
        self.send(self._param_value(name))

    def _on_set_mode(self, msg: Any, now: float) -> None:
        cm = int(msg.custom_mode)
        self.vehicle.command(
            176,
            (float(msg.base_mode), float((cm >> 16) & 0xFF), float((cm >> 24) & 0xFF)) + (0.0,) * 4,
        )

    def _on_timesync(self, msg: Any, now: float) -> None:
        if msg.tc1 == 0:
            self.send(self.mav.timesync_encode(int(self._wall_usec() * 1000), msg.ts1))


def _cm(v: float) -> int:
    return max(-32768, min(32767, round(v * 100)))
