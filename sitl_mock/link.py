"""The MAVLink face of one vehicle: a UDP socket, and the dispatch of what arrives on it.

MAVLink 2, system id = the vehicle's, component 1 (autopilot). The vehicle with system id s
sends to ``127.0.0.1:base_port + s - 1`` from an ephemeral port and answers whoever talks to
it there, exactly like PX4 SITL's offboard link.

Incoming datagrams are split and decoded by :mod:`sitl_mock.framing` (what cannot be decoded
is counted and dropped, never raised), filtered by target, and dispatched: heartbeats to the
vehicle's flavour (and a ground station's one opens the link to STATUSTEXT, where the flavour
wants that), commands and modes to the flavour (the message-protocol commands, like
SET_MESSAGE_INTERVAL, to :mod:`sitl_mock.telemetry`), setpoints to the vehicle, parameters
through the flavour's encoding and its rule for a PARAM_SET of the wrong type. A handler that
raises on a well-formed message is a bug of the mock: it is reported through ``on_error``
(the fleet's error list), not counted as a bad packet.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Result
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import FrameError, Message, Packer, PacketRecorder, Unpacker, split_frames
from sitl_mock.telemetry import Telemetry
from sitl_mock.vehicle import Vehicle

__all__ = ["LinkStats", "VehicleLink"]

M = mavlink
#: Receive buffer asked for (the kernel caps it at net.core.rmem_max): bursts from many
#: clients must not be lost before the loop reads them.
RCVBUF = 1 << 20
#: Largest datagram read (MAVLink 2's longest frame is 280 bytes).
MAX_DATAGRAM = 4096

_CMD_REQUEST_MESSAGE = 512
_CMD_SET_MESSAGE_INTERVAL = 511
_CMD_GET_MESSAGE_INTERVAL = 510
_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
#: Global frames of SET_POSITION_TARGET_GLOBAL_INT, and those whose altitude is above home.
_GLOBAL_FRAMES = (
    M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    M.MAV_FRAME_GLOBAL,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
)
_RELATIVE_ALT_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
#: Messages that carry a target system (and maybe component) the vehicle must check.
_TARGETED = frozenset(
    {
        M.MAVLINK_MSG_ID_COMMAND_LONG,
        M.MAVLINK_MSG_ID_COMMAND_INT,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
        M.MAVLINK_MSG_ID_PARAM_SET,
        M.MAVLINK_MSG_ID_SET_MODE,
    }
)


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


def _param_name(raw: str | bytes) -> str:
    name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw
    return name.rstrip("\x00")


class VehicleLink:
    """One vehicle's UDP endpoint.

    Parameters
    ----------
    vehicle : the vehicle it speaks for.
    dest : (host, port) the client listens on.
    faults : the vehicle's fault knobs (link loss, drop probability).
    clock : fleet time in seconds (for fault windows and stream schedules).
    wall_usec : wall-clock µs (for the recorder and TIMESYNC).
    recorder : shared packet recorder (.tlog), or None.
    on_error : where a handler's exception goes (as text); None raises it.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        dest: tuple[str, int],
        faults: VehicleFaults,
        clock: Callable[[], float],
        wall_usec: Callable[[], int],
        recorder: PacketRecorder | None = None,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.dest = dest
        self.faults = faults
        self._clock = clock
        self._wall_usec = wall_usec
        self.recorder = recorder
        self.on_error = on_error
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
        self.packer = Packer(vehicle.system_id)
        self.mav = self.packer.mav
        self._unpacker = Unpacker()
        self.telemetry = Telemetry(vehicle, self.mav, faults)
        self._param_names = sorted(vehicle.param_types)
        self._param_index = {name: i for i, name in enumerate(self._param_names)}
        self.on_rates_changed: Callable[[], None] | None = None
        """Called after SET_MESSAGE_INTERVAL changed a stream (the fleet retunes its tick)."""
        self._handlers: dict[int, Callable[[Message], None]] = {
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

    # ------------------------------------------------------------------ lifecycle
    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ output
    def send(self, msg: Message) -> None:
        """Pack and send one message (unless a fault eats it)."""
        if self.faults.drop(self._clock()):
            self.stats.tx_fault_dropped += 1
            return
        buf = self.packer.pack(msg)
        try:
            self.sock.sendto(buf, self.dest)
        except OSError:
            self.stats.tx_errors += 1
            return
        self.stats.tx_packets += 1
        if self.recorder is not None:
            self.recorder.write(self._wall_usec(), buf)

    def tick(self, now: float) -> None:
        """Send what changed since the last call, then what is due at fleet time ``now``."""
        self.flush_changes()
        for msg in self.telemetry.due(now):
            self.send(msg)

    def flush_changes(self) -> None:
        """Send at once what a state change sends (see :meth:`Telemetry.changes`)."""
        for msg in self.telemetry.changes():
            self.send(msg)

    # ------------------------------------------------------------------ input
    def on_readable(self) -> None:
        """Drain the socket."""
        while True:
            try:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.stats.rx_malformed += 1
                return
            self.handle_datagram(data)

    def handle_datagram(self, data: bytes) -> None:
        self.stats.rx_datagrams += 1
        if self.faults.drop(self._clock()):
            self.stats.rx_fault_dropped += 1
            return
        frames, junk = split_frames(data)
        self.stats.rx_malformed += junk
        for frame in frames:
            self._handle_frame(frame)
        self.flush_changes()

    def _handle_frame(self, frame: bytes) -> None:
        st = self.stats
        msg = self._unpacker.decode(frame)
        if msg is FrameError.UNKNOWN_ID:
            st.rx_unknown += 1
            return
        if msg is FrameError.MALFORMED:
            st.rx_malformed += 1
            return
        msgid: int = msg.get_msgId()
        if msgid in _TARGETED:
            tsys = msg.target_system
            tcomp = getattr(msg, "target_component", 0)
            if (tsys != 0 and tsys != self.vehicle.system_id) or tcomp not in (0, 1):
                st.rx_other_target += 1
                return
        st.rx_packets += 1
        st.by_msgid[msgid] = st.by_msgid.get(msgid, 0) + 1
        if self.recorder is not None:
            self.recorder.write(self._wall_usec(), frame)
        handler = self._handlers.get(msgid)
        if handler is None:
            st.rx_unhandled += 1
            return
        try:
            handler(msg)
        except Exception as e:  # a bug of the mock: the fleet goes on, the tests see it
            if self.on_error is None:
                raise
            self.on_error(
                f"vehicle {self.vehicle.system_id} {msg.get_type()} handler: {e!r} ({msg})"
            )

    # ------------------------------------------------------------------ handlers
    def _on_heartbeat(self, msg: Message) -> None:
        src = msg.get_srcSystem()
        if src == self.vehicle.system_id:
            return
        mav_type = int(msg.type)
        if mav_type == M.MAV_TYPE_GCS:
            self.telemetry.gcs_heard = True
        self.vehicle.note_heartbeat(src, mav_type)

    def _ack(self, msg: Message, command: int, result: int) -> None:
        self.send(
            self.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _link_command(self, command: int, p: tuple[float, ...]) -> Result | None:
        """Message-protocol commands; None when the vehicle's autopilot should handle it."""
        if command not in (
            _CMD_SET_MESSAGE_INTERVAL,
            _CMD_GET_MESSAGE_INTERVAL,
            _CMD_REQUEST_MESSAGE,
            _CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        ):
            return None
        tel = self.telemetry
        msgid = int(p[0]) if math.isfinite(p[0]) else -1
        if command == _CMD_SET_MESSAGE_INTERVAL:
            result = tel.set_message_interval(msgid, p[1], self._clock())
            if result is Result.ACCEPTED and self.on_rates_changed is not None:
                self.on_rates_changed()
            return result
        if command == _CMD_GET_MESSAGE_INTERVAL:
            if msgid not in mavlink.mavlink_map:
                return Result.DENIED
            self.send(self.mav.message_interval_encode(msgid, tel.message_interval_us(msgid)))
            return Result.ACCEPTED
        if command == _CMD_REQUEST_MESSAGE:
            ap = self.vehicle.autopilot
            if msgid == M.MAVLINK_MSG_ID_PARAM_VALUE:
                return Result.UNSUPPORTED
            out = tel.build(msgid)
            if out is not None:
                self.send(out)
                return Result.ACCEPTED
            # one it sends, but has nothing for yet (HOME_POSITION before home): ACCEPTED
            return Result.ACCEPTED if msgid in ap.streams else ap.request_unavailable
        self.send(tel.build(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
        return Result.ACCEPTED

    def _on_command(self, msg: Message, p: tuple[float, ...], is_int: bool) -> None:
        command = int(msg.command)
        result = self._link_command(command, p)
        if result is None:
            result = self.vehicle.autopilot.command(command, p, is_int=is_int)
        self._ack(msg, command, int(result))

    def _on_command_long(self, msg: Message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._on_command(msg, p, False)

    def _on_command_int(self, msg: Message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._on_command(msg, p, True)

    def _on_sp_local(self, msg: Message) -> None:
        self.vehicle.set_position_target(
            msg.coordinate_frame,
            msg.type_mask,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
        )

    def _on_sp_global(self, msg: Message) -> None:
        v = self.vehicle
        frame = msg.coordinate_frame
        if frame not in _GLOBAL_FRAMES:
            self.stats.rx_unhandled += 1
            return
        alt = msg.alt
        if frame in _RELATIVE_ALT_FRAMES:
            alt += v.home[2]
        e, n, u = v.home_frame.from_geodetic(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt)
        v.set_position_target(
            M.MAV_FRAME_LOCAL_NED,
            msg.type_mask,
            (n, e, -u),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
        )

    def _param_value(self, name: str) -> Message:
        v = self.vehicle
        ptype = v.param_types[name]
        return self.mav.param_value_encode(
            name.encode("ascii"),
            v.autopilot.encode_param(v.params[name], ptype),
            ptype,
            len(self._param_names),
            self._param_index[name],
        )

    def _on_param_read(self, msg: Message) -> None:
        name = _param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index >= len(self._param_names):
                return
            name = self._param_names[msg.param_index]
        if name in self.vehicle.param_types:
            self.send(self._param_value(name))

    def _on_param_list(self, msg: Message) -> None:
        for name in self._param_names:
            self.send(self._param_value(name))

    def _on_param_set(self, msg: Message) -> None:
        name = _param_name(msg.param_id)
        v = self.vehicle
        if name not in v.param_types:
            return  # both firmwares stay silent for unknown parameters
        if not v.autopilot.param_set_accepted(name, msg.param_type):
            return  # PX4: a PARAM_SET of the wrong type is ignored, unanswered
        value = v.autopilot.decode_param(msg.param_value, msg.param_type)
        if math.isfinite(value):
            v.set_param(name, value, remote=True)
        self.send(self._param_value(name))

    def _on_set_mode(self, msg: Message) -> None:
        self.vehicle.autopilot.set_mode(int(msg.base_mode), int(msg.custom_mode))

    def _on_timesync(self, msg: Message) -> None:
        if msg.tc1 == 0:
            self.send(self.mav.timesync_encode(int(self._wall_usec() * 1000), msg.ts1))
