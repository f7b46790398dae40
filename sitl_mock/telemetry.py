"""What one vehicle tells the world, and when: the telemetry messages and their schedule.

:class:`Telemetry` builds each message from the vehicle's state and its flavour (HEARTBEAT
with the flavour's autopilot id, type, base_mode, mode number and system_status; SYS_STATUS
with its sensor bits; positions, battery, home...), keeps the per-message stream intervals
(the flavour's defaults; SET_MESSAGE_INTERVAL changes them) and says which messages are due
at a given fleet time, plus the ones a state change sends at once. STATUSTEXT is split into
MAVLink 2 chunks of 50 bytes (``id`` and ``chunk_seq``, an empty chunk closing a text of a
multiple of 50), and goes out only where the flavour lets it (PX4: once a ground station's
HEARTBEAT was heard; :attr:`Telemetry.gcs_heard`). It neither sends nor reads the clock:
:class:`sitl_mock.link.VehicleLink` does both.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import BatteryState, Result
from sitl_mock.dynamics import attitude
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import Message
from sitl_mock.vehicle import Vehicle

__all__ = ["MAX_RATE_HZ", "STATUSTEXT_LEN", "Telemetry", "statustext_chunks"]

M = mavlink
#: The fastest any stream may be set to (Hz).
MAX_RATE_HZ = 200.0
#: STATUSTEXT's text field holds this many bytes.
STATUSTEXT_LEN = 50
#: STATUSTEXT chunk ids run 1..this, then wrap (0 means "a text of one chunk").
MAX_CHUNK_ID = 0xFFFF

_CHARGE_STATES = {
    BatteryState.OK: M.MAV_BATTERY_CHARGE_STATE_OK,
    BatteryState.LOW: M.MAV_BATTERY_CHARGE_STATE_LOW,
    BatteryState.CRITICAL: M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
}
#: Current draw (cA) armed and disarmed, as SYS_STATUS and BATTERY_STATUS report it.
_CURRENT_ARMED = 1500
_CURRENT_IDLE = 50


def statustext_chunks(text: str) -> list[bytes]:
    """``text`` (ASCII) as STATUSTEXT's 50-byte chunks: one if it fits, else as many as it
    takes, plus an empty one when the last is full (so the reader knows the text ended)."""
    raw = text.encode("ascii", "replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [raw]
    out = [raw[i : i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(out[-1]) == STATUSTEXT_LEN:
        out.append(b"")
    return out


def _cm(v: float) -> int:
    """m/s as GLOBAL_POSITION_INT's cm/s int16."""
    return max(-32768, min(32767, round(v * 100)))


class Telemetry:
    """The messages of one vehicle and their schedule.

    Parameters
    ----------
    vehicle : whose state the messages carry.
    mav : the pymavlink encoder of the vehicle's link (:attr:`sitl_mock.framing.Packer.mav`).
    faults : the vehicle's fault knobs (SYS_STATUS reports the configured drop rate).
    """

    def __init__(self, vehicle: Vehicle, mav: mavlink.MAVLink, faults: VehicleFaults) -> None:
        self.vehicle = vehicle
        self.mav = mav
        self.faults = faults
        ap = vehicle.autopilot
        self.default_rates = dict(ap.default_rates)
        """The flavour's streams sent without being asked for (Hz)."""
        self.intervals: dict[int, float] = {k: 1.0 / v for k, v in self.default_rates.items()}
        """Stream interval (s) per message id; a stopped stream has none."""
        self._due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._next_due = 0.0
        self.slack = 0.0
        """Seconds early a stream may go out: half the fleet's tick, whose rate the fleet
        picks to divide every fast stream's interval. A stream sent within it is due again
        one interval after that tick, so it keeps to the tick grid (a 50 ms stream on a
        20 ms tick would alternate 40 and 60 ms gaps). Stepped by hand (0), each stream keeps
        its own phase."""
        self._sent_state: tuple[bool, int] | None = None
        self._sent_landed: int | None = None
        self._sent_home: int | None = None
        self._chunk_id = 0
        self.gcs_heard = False
        """Whether a HEARTBEAT of MAV_TYPE_GCS came over this link (PX4 sends STATUSTEXT only
        then)."""

    # ------------------------------------------------------------------ messages
    def heartbeat(self) -> Message:
        v = self.vehicle
        ap = v.autopilot
        return self.mav.heartbeat_encode(
            ap.mav_type, ap.mav_autopilot, ap.base_mode(), ap.custom_mode(), ap.system_status()
        )

    def sys_status(self) -> Message:
        v = self.vehicle
        present, enabled, health = v.autopilot.sensor_bits()
        level = v.battery
        return self.mav.sys_status_encode(
            present,
            enabled,
            health,
            200,
            int((14.0 + 2.8 * level) * 1000),
            _CURRENT_ARMED if v.armed else _CURRENT_IDLE,
            int(level * 100),
            int(self.faults.drop_probability * 10000),
            0,
            0,
            0,
            0,
            0,
        )

    def statustext(self, severity: int, text: str) -> list[Message]:
        """``text`` as STATUSTEXT messages (:func:`statustext_chunks`; a text of several
        chunks gets the next chunk id)."""
        chunks = statustext_chunks(text)
        if len(chunks) == 1:
            return [self.mav.statustext_encode(severity, chunks[0])]
        self._chunk_id = self._chunk_id % MAX_CHUNK_ID + 1
        return [
            self.mav.statustext_encode(severity, c, self._chunk_id, i) for i, c in enumerate(chunks)
        ]

    def statustext_allowed(self) -> bool:
        """Whether this link may hear STATUSTEXT now (the flavour's rule)."""
        return self.gcs_heard or not self.vehicle.autopilot.statustext_needs_gcs

    def build(self, msgid: int) -> Message | None:
        """The message ``msgid`` as of now, or None where there is nothing to say."""
        v = self.vehicle
        mav = self.mav
        s = v.state
        boot_ms = int(v.t * 1000) & 0xFFFFFFFF
        ap = v.autopilot
        if msgid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if not v.gps_ok:
                return None
            ned = v.reported_position()
            lat, lon, alt = v.geodetic(ned) if ap.global_position_known() else (0.0, 0.0, 0.0)
            hdg = int(math.degrees(s.yaw) * 100) % 36000
            return mav.global_position_int_encode(
                boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                round(v.relative_alt(ned) * 1000),
                _cm(s.vel[0]),
                _cm(s.vel[1]),
                _cm(s.vel[2]),
                hdg,
            )
        if msgid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if not ap.local_position_known():
                return None
            ned = v.reported_position()
            return mav.local_position_ned_encode(
                boot_ms, ned[0], ned[1], ned[2], s.vel[0], s.vel[1], s.vel[2]
            )
        if msgid == M.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch = attitude(s)
            return mav.attitude_encode(boot_ms, roll, pitch, s.yaw, 0.0, 0.0, s.yaw_rate)
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if msgid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self.sys_status()
        if msgid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(0, int(v.landed_state))
        if msgid == M.MAVLINK_MSG_ID_HOME_POSITION:
            if not ap.home_known():
                return None
            lat, lon, alt = v.home
            hn, he, hd = v.home_ned
            return mav.home_position_encode(
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                hn,
                he,
                hd + v.home_offset_down,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                int(v.t * 1e6),
            )
        if msgid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            level = v.battery
            cell = int((3.5 + 0.7 * level) * 1000)
            return mav.battery_status_encode(
                0,
                M.MAV_BATTERY_FUNCTION_ALL,
                M.MAV_BATTERY_TYPE_LIPO,
                32767,
                [cell] * 4 + [65535] * 6,
                _CURRENT_ARMED if v.armed else _CURRENT_IDLE,
                -1,
                -1,
                int(level * 100),
                int(level * v.config.battery_endurance),
                _CHARGE_STATES[v.autopilot.battery_state()],
            )
        if msgid == M.MAVLINK_MSG_ID_ALTITUDE:
            amsl = v.origin[2] - s.pos[2]
            rel = v.relative_alt((s.pos[0], s.pos[1], s.pos[2]))
            return mav.altitude_encode(
                int(v.t * 1e6), amsl, amsl, -s.pos[2], rel, math.nan, s.height()
            )
        if msgid == ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            flags = ap.ekf_flags()
            if flags is None:
                return None
            return ardupilotmega.MAVLink_ekf_status_report_message(flags, 0.0, 0.0, 0.0, 0.0, 0.0)
        if msgid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            ap = v.autopilot
            return mav.autopilot_version_encode(
                ap.capabilities,
                ap.flight_sw_version,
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

    # ------------------------------------------------------------------ when
    def due(self, now: float) -> list[Message]:
        """The stream messages due at fleet time ``now`` (each stream then waits its interval;
        one that fell behind restarts from now rather than bursting)."""
        if now < self._next_due - self.slack:
            return []
        out: list[Message] = []
        nxt = math.inf
        for msgid, interval in self.intervals.items():
            due = self._due[msgid]
            if now >= due - self.slack:
                msg = self.build(msgid)
                if msg is not None:
                    out.append(msg)
                due = now + interval if self.slack > 0 else due + interval
                if due <= now:
                    due = now + interval
                self._due[msgid] = due
            if due < nxt:
                nxt = due
        self._next_due = nxt
        return out

    def changes(self) -> list[Message]:
        """What a change sends at once: a HEARTBEAT on every mode change (and armed change,
        where the flavour does), EXTENDED_SYS_STATE on every landed change (while it streams),
        HOME_POSITION when home is set or moves, and the vehicle's queued statustexts (dropped
        where this link may not hear them)."""
        v = self.vehicle
        ap = v.autopilot
        out: list[Message] = []
        mode = ap.custom_mode()
        sent = self._sent_state
        if sent is None or sent[1] != mode or (sent[0] != v.armed and ap.heartbeat_on_arming):
            self._sent_state = (v.armed, mode)
            out.append(self.heartbeat())
        landed = int(v.landed_state)
        if landed != self._sent_landed:
            self._sent_landed = landed
            if M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE in self.intervals:
                out.append(self.mav.extended_sys_state_encode(0, landed))
        if v.home_version != self._sent_home and ap.home_known():
            self._sent_home = v.home_version
            home = self.build(M.MAVLINK_MSG_ID_HOME_POSITION)
            if home is not None:
                out.append(home)
        if v.statustexts:
            if self.statustext_allowed():
                for severity, text in v.statustexts:
                    out += self.statustext(severity, text)
            v.statustexts.clear()
        return out

    def set_message_interval(self, msgid: int, interval_us: float, now: float) -> Result:
        """SET_MESSAGE_INTERVAL at fleet time ``now``: -1 stops a stream, 0 restores its
        default (which may be off); only the flavour's streams can be set."""
        if msgid not in self.vehicle.autopilot.streams or not math.isfinite(interval_us):
            return Result.DENIED
        if interval_us < 0 or (interval_us == 0 and msgid not in self.default_rates):
            self.intervals.pop(msgid, None)
            self._due.pop(msgid, None)
            return Result.ACCEPTED
        if interval_us == 0:
            interval = 1.0 / self.default_rates[msgid]
        else:
            interval = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        self.intervals[msgid] = interval
        self._due[msgid] = now
        self._next_due = 0.0
        return Result.ACCEPTED

    def message_interval_us(self, msgid: int) -> int:
        """MESSAGE_INTERVAL's interval: µs, or -1 for a stream that is not sent."""
        iv = self.intervals.get(msgid)
        return -1 if iv is None else int(iv * 1e6)

    def max_rate(self) -> float:
        """The fastest stream rate (Hz)."""
        return max((1.0 / i for i in self.intervals.values()), default=0.0)
