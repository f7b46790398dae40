"""What one vehicle tells the world, and when: the telemetry messages and their schedule.

:class:`Telemetry` builds each message from the vehicle's state (HEARTBEAT with the flavour's
autopilot id and mode number, SYS_STATUS health bits, positions, battery, home...), keeps the
per-message stream intervals (SET_MESSAGE_INTERVAL changes them) and says which messages are
due at a given fleet time, plus the ones a state change sends at once. It neither sends nor
reads the clock: :class:`sitl_mock.link.VehicleLink` does both.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import BatteryState, Result
from sitl_mock.dynamics import attitude
from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import Message
from sitl_mock.vehicle import Vehicle

__all__ = ["DEFAULT_RATES_HZ", "MAX_RATE_HZ", "Telemetry"]

M = mavlink
#: Default stream rates (Hz). PX4's "normal" link rates, with positions at ~10 Hz and
#: EXTENDED_SYS_STATE at the onboard link's 5 Hz: it is MAVSDK's only source of the landed
#: state (what MAVSDK needs from a vehicle is listed in docs/design.md §5).
#: SET_MESSAGE_INTERVAL changes them.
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
#: The fastest any stream may be set to (Hz).
MAX_RATE_HZ = 200.0
#: STATUSTEXT's text field holds this many characters.
STATUSTEXT_LEN = 50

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
_BASE_MODE = (
    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED
    | M.MAV_MODE_FLAG_AUTO_ENABLED
)
_CHARGE_STATES = {
    BatteryState.OK: M.MAV_BATTERY_CHARGE_STATE_OK,
    BatteryState.LOW: M.MAV_BATTERY_CHARGE_STATE_LOW,
    BatteryState.CRITICAL: M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
}
#: Current draw (cA) armed and disarmed, as SYS_STATUS and BATTERY_STATUS report it.
_CURRENT_ARMED = 1500
_CURRENT_IDLE = 50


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
        self.intervals: dict[int, float] = {k: 1.0 / v for k, v in DEFAULT_RATES_HZ.items()}
        """Stream interval (s) per message id; a stopped stream has none."""
        self._due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._next_due = 0.0
        self._sent_state: tuple[bool, int] | None = None
        self._sent_landed: int | None = None

    # ------------------------------------------------------------------ messages
    def heartbeat(self) -> Message:
        v = self.vehicle
        base = _BASE_MODE
        if v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if not v.healthy:
            status = M.MAV_STATE_UNINIT
        elif v.battery_critical():
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, v.autopilot.mav_autopilot, base, v.custom_mode, status
        )

    def sys_status(self) -> Message:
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
            _CURRENT_ARMED if v.armed else _CURRENT_IDLE,
            int(level * 100),
            int(self.faults.drop_probability * 10000),
            0,
            0,
            0,
            0,
            0,
        )

    def statustext(self, severity: int, text: str) -> Message:
        return self.mav.statustext_encode(
            severity, text.encode("ascii", "replace")[:STATUSTEXT_LEN]
        )

    def build(self, msgid: int) -> Message | None:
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
            return self.heartbeat()
        if msgid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self.sys_status()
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
            h = -s.pos[2]
            return mav.altitude_encode(
                int(v.t * 1e6), v.home[2] + h, v.home[2] + h, h, h, math.nan, s.height()
            )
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
        if now < self._next_due:
            return []
        out: list[Message] = []
        nxt = math.inf
        for msgid, interval in self.intervals.items():
            due = self._due[msgid]
            if now >= due:
                msg = self.build(msgid)
                if msg is not None:
                    out.append(msg)
                due += interval
                if due <= now:
                    due = now + interval
                self._due[msgid] = due
            if due < nxt:
                nxt = due
        self._next_due = nxt
        return out

    def changes(self) -> list[Message]:
        """What a change sends at once: a HEARTBEAT on every arm/mode change,
        EXTENDED_SYS_STATE on every landed change, and the vehicle's queued statustexts."""
        v = self.vehicle
        out: list[Message] = []
        state = (v.armed, v.custom_mode)
        if state != self._sent_state:
            self._sent_state = state
            out.append(self.heartbeat())
        landed = int(v.landed_state)
        if landed != self._sent_landed:
            self._sent_landed = landed
            out.append(self.mav.extended_sys_state_encode(0, landed))
        if v.statustexts:
            out += [self.statustext(severity, text) for severity, text in v.statustexts]
            v.statustexts.clear()
        return out

    def set_message_interval(self, msgid: int, interval_us: float, now: float) -> Result:
        """SET_MESSAGE_INTERVAL at fleet time ``now``: -1 stops a stream, 0 restores its
        default rate; only the default streams can be set."""
        if msgid not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
            return Result.DENIED
        if interval_us < 0:
            self.intervals.pop(msgid, None)
            self._due.pop(msgid, None)
            return Result.ACCEPTED
        if interval_us == 0:
            interval = 1.0 / DEFAULT_RATES_HZ[msgid]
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
