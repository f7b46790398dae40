"""One vehicle over MAVLink: the :class:`VehicleLink` contract and its MAVSDK 4 implementation.

The flight talks to every vehicle through :class:`VehicleLink` only; nothing else in
apf_mav imports mavsdk. :class:`MavsdkFleet` owns the one ``Mavsdk`` of the whole fleet
(one connection per vehicle, systems told apart by ``get_system_id()``, DESIGN.md §5) and
hands out a :class:`MavsdkVehicleLink` per vehicle.

Threads. MAVSDK calls back on its own threads; the callbacks here only parse the message
fields and assign immutable values (a tuple per position sample), so the event loop and the
watchdog thread read a consistent :class:`VehicleState` without locks. Blocking MAVSDK calls
(arm, takeoff, mode changes, parameters) run in an executor sized for the fleet, so that 50
vehicles' commands never queue in front of each other; velocity setpoints are a
non-blocking C call (≈ 2 µs, measured) and are made directly, from the loop or from the
watchdog thread.

Frames. Positions come from GLOBAL_POSITION_INT (lat, lon, alt AMSL) converted to the
mission's ENU frame with pymap3d, never from a vehicle's own local NED frame (each has its
own origin). Velocities go out in NED: :func:`enu_to_ned` is the one conversion.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol, TypeVar

import numpy as np
import pymap3d

from apf_mav.errors import FlightError
from apf_mav.mission import FlightConfig, Origin

__all__ = [
    "ARDUPILOT",
    "PX4",
    "Autopilot",
    "MavsdkFleet",
    "MavsdkVehicleLink",
    "Sample",
    "VehicleLink",
    "VehicleState",
    "enu_to_ned",
    "ned_to_enu",
    "to_enu",
]

T = TypeVar("T")

#: Messages recorded from each vehicle (re-encoded into the .tlog) and parsed for its state.
RECORDED = (
    "HEARTBEAT",
    "SYS_STATUS",
    "EXTENDED_SYS_STATE",
    "GLOBAL_POSITION_INT",
    "HOME_POSITION",
    "BATTERY_STATUS",
    "STATUSTEXT",
    "COMMAND_ACK",
)

#: MAV_MODE_FLAG_SAFETY_ARMED.
_ARMED_FLAG = 128
#: SYS_STATUS sensor bits: gyro, accel, mag, baro, GPS, AHRS, prearm check.
_SENSOR_GPS = 32
_HEALTH_BASIC = 1 | 2 | 4 | 8 | 0x200000
_PREARM = 0x10000000
#: MAV_AUTOPILOT values.
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

#: Seconds the setpoint stream flows before the switch to offboard (PX4 wants > 2 Hz first).
OFFBOARD_PRIME_S = 1.0
#: Seconds a best-effort safety command (hold, land) may take on a link's exit.
EXIT_COMMAND_TIMEOUT_S = 3.0


def enu_to_ned(v: Sequence[float]) -> tuple[float, float, float]:
    """A vector in the world's ENU axes to NED: ``(vn, ve, vd) = (vy, vx, −vz)``.

    The one place the flight converts frames (DESIGN.md §2); :func:`ned_to_enu` inverts it.
    """
    return (float(v[1]), float(v[0]), -float(v[2]))


def ned_to_enu(v: Sequence[float]) -> tuple[float, float, float]:
    """NED to ENU: ``(vx, vy, vz) = (ve, vn, −vd)``; the inverse of :func:`enu_to_ned`."""
    return (float(v[1]), float(v[0]), -float(v[2]))


# --------------------------------------------------------------------------------------------
# Autopilot quirks, in one place, chosen from the HEARTBEAT's autopilot field.


@dataclass(frozen=True)
class Autopilot:
    """What differs between autopilots: mode numbers and the failsafe parameters.

    ``mode_name(custom_mode)`` decodes a HEARTBEAT; ``commanded_mode`` is the mode the
    vehicle is in while the controller flies it (PX4 OFFBOARD; ArduPilot GUIDED, to which
    MAVSDK maps offboard); ``failsafe_params(flight, home_xy)`` lists the parameters
    preflight sets so that the vehicle holds or lands by itself if the controller dies.
    """

    name: str
    commanded_mode: str
    decode: Callable[[int], str]
    params: Callable[[FlightConfig, tuple[float, float], float], list[tuple[str, float, bool]]]

    def mode_name(self, custom_mode: int) -> str:
        return self.decode(custom_mode)

    def failsafe_params(
        self, flight: FlightConfig, home_xy: tuple[float, float], ground: float
    ) -> list[tuple[str, float, bool]]:
        """``(name, value, is_int)`` to set before flying."""
        return self.params(flight, home_xy, ground)


_PX4_AUTO = {2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS", 8: "FOLLOW"}
_PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}


def _px4_mode(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return _PX4_AUTO.get(sub, f"AUTO.{sub}")
    return _PX4_MAIN.get(main, f"MODE{main}")


def _px4_params(
    flight: FlightConfig, home_xy: tuple[float, float], ground: float
) -> list[tuple[str, float, bool]]:
    # The autopilot's own fallback never flies anywhere: RTL goes straight through the
    # obstacles (DESIGN.md §3), so `return` falls back to landing where it is.
    hold = flight.on_abort == "hold"
    out: list[tuple[str, float, bool]] = [
        ("COM_OF_LOSS_T", float(flight.link_timeout_s), False),
        ("COM_OBL_RC_ACT", 5.0 if hold else 4.0, True),  # 5 Hold, 4 Land
        ("NAV_DLL_ACT", 1.0 if hold else 3.0, True),  # 1 Hold, 3 Land
    ]
    fence = flight.geofence
    if fence is not None:
        # PX4's fence is a cylinder around home: the smallest one holding the mission's box
        # (the box itself is enforced on every command by the flight).
        xs, ys = (fence.min[0], fence.max[0]), (fence.min[1], fence.max[1])
        corners = [(x, y) for x in xs for y in ys]
        radius = max(math.dist(home_xy, c) for c in corners)
        out += [
            ("GF_MAX_HOR_DIST", round(radius + 5.0, 1), False),
            ("GF_MAX_VER_DIST", round(fence.max[2] - ground + 5.0, 1), False),
            ("GF_ACTION", 2.0 if hold else 5.0, True),  # 2 Hold, 5 Land
        ]
    return out


_APM_COPTER = {
    0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND",
}  # fmt: skip


def _apm_mode(custom_mode: int) -> str:
    return _APM_COPTER.get(custom_mode, f"MODE{custom_mode}")


def _apm_params(
    flight: FlightConfig, home_xy: tuple[float, float], ground: float
) -> list[tuple[str, float, bool]]:
    # GCS failsafe 5 = land; velocity targets expire after GUID_TIMEOUT.
    return [
        ("FS_GCS_ENABLE", 5.0, True),
        ("GUID_TIMEOUT", max(float(flight.link_timeout_s), 1.0), False),
    ]


PX4 = Autopilot("PX4", "OFFBOARD", _px4_mode, _px4_params)
ARDUPILOT = Autopilot("ArduPilot", "GUIDED", _apm_mode, _apm_params)


def autopilot_for(mav_autopilot: int) -> Autopilot:
    """The quirks for a HEARTBEAT's ``autopilot`` field (PX4 unless it says ArduPilot)."""
    return ARDUPILOT if mav_autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA else PX4


# --------------------------------------------------------------------------------------------
# State


@dataclass(frozen=True, slots=True)
class Sample:
    """One position sample as received: geodetic (lat °, lon °, alt m AMSL), NED velocity,
    when it arrived (``time.monotonic()``). ``enu`` converts it (the flight converts the
    whole fleet's samples at once with :func:`to_enu`; MAVSDK's threads never do)."""

    seq: int
    geodetic: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    received: float
    origin: Origin

    @property
    def enu(self) -> tuple[float, float, float]:
        return _enu(self.origin, *self.geodetic)


def to_enu(origin: Origin, geodetic: np.ndarray) -> np.ndarray:
    """(n, 3) lat °, lon °, alt m → (n, 3) ENU metres at ``origin`` (pymap3d, vectorised)."""
    e, n, u = pymap3d.geodetic2enu(
        geodetic[:, 0], geodetic[:, 1], geodetic[:, 2], origin.lat, origin.lon, origin.alt
    )
    out: np.ndarray = np.column_stack([e, n, u])
    return out


@dataclass
class VehicleState:
    """A vehicle's live state; written by MAVSDK's threads, one immutable value at a time."""

    system_id: int
    sample: Sample | None = None
    armed: bool = False
    mode: str = "UNKNOWN"
    landed_state: int = 0  # MAV_LANDED_STATE: 1 on ground, 2 in air, 3 takeoff, 4 landing
    battery: float = math.nan  # 0..1
    sensors_ok: bool = False
    gps_ok: bool = False
    armable: bool = False
    home: tuple[float, float, float] | None = None  # lat, lon, alt
    autopilot: int = 0
    last_heard: float = -math.inf  # monotonic time of the last message of any kind
    statustexts: deque[str] = field(default_factory=lambda: deque(maxlen=20))

    @property
    def in_air(self) -> bool:
        return self.landed_state in (2, 3, 4)

    def link_age(self, now: float | None = None) -> float:
        return (time.monotonic() if now is None else now) - self.last_heard


#: A record for the .tlog: (unix µs, system id, component id, message name, fields).
Record = tuple[int, int, int, str, dict[str, Any]]


class VehicleLink(Protocol):
    """One vehicle, whatever carries it. Every method names the vehicle in its errors.

    An async context manager: leaving it — normally, on an error or on cancellation —
    leaves the vehicle holding (in the air) or as it was (on the ground).
    """

    name: str
    system_id: int
    state: VehicleState
    autopilot: Autopilot
    setpoints_sent: int

    async def wait_ready(self, within: float) -> None: ...
    async def set_params(self, params: Sequence[tuple[str, float, bool]]) -> None: ...
    async def request_position_rate(self, hz: float) -> None: ...
    async def arm(self) -> None: ...
    async def takeoff(self, altitude: float) -> None: ...
    async def start_offboard(self) -> None: ...
    def send_velocity(self, ned: tuple[float, float, float], yaw_deg: float) -> None: ...
    async def hold(self) -> None: ...
    async def land(self) -> None: ...
    async def disarm(self) -> None: ...
    def emergency_zero(self) -> None: ...
    def emergency_hold(self) -> None: ...
    async def __aenter__(self) -> VehicleLink: ...
    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


# --------------------------------------------------------------------------------------------
# MAVSDK 4


def _enu(origin: Origin, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat, origin.lon, origin.alt)
    return (float(e), float(n), float(u))


class MavsdkVehicleLink:
    """:class:`VehicleLink` over one MAVSDK ``System``; built by :class:`MavsdkFleet`."""

    def __init__(
        self,
        name: str,
        system: Any,
        origin: Origin,
        executor: ThreadPoolExecutor,
        record: Callable[[Record], None] | None = None,
    ) -> None:
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.param import Param
        from mavsdk.plugins.telemetry import Telemetry

        self.name = name
        self.system = system
        raw = system._system
        self.system_id = int(raw.get_system_id())
        self.state = VehicleState(self.system_id)
        self.autopilot = PX4
        self._origin = origin
        self._executor = executor
        self._record = record
        self._telemetry = Telemetry(raw)
        self._action = Action(raw)
        self._offboard = Offboard(raw)
        self._param = Param(raw)
        self._direct = MavlinkDirect(raw)
        self._seq = 0
        self._lock = threading.Lock()
        self.offboard_started = False
        self.setpoints_sent = 0
        self.last_setpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._subs: list[Any] = []
        for name_ in RECORDED:
            self._subs.append(self._direct.subscribe_message(name_, self._on_message))

    # -- telemetry ---------------------------------------------------------------------------
    def _on_message(self, msg: Any, _user: Any) -> None:
        """MAVSDK thread: parse, update the state, hand the fields to the recorder."""
        if msg.system_id != self.system_id:
            return
        now = time.monotonic()
        try:
            f: dict[str, Any] = json.loads(msg.fields_json)
        except ValueError:
            return
        s = self.state
        s.last_heard = now
        name = msg.message_name
        if name == "GLOBAL_POSITION_INT":
            geo = (f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] * 1e-3)
            with self._lock:
                self._seq += 1
                seq = self._seq
            vel = (f["vx"] * 0.01, f["vy"] * 0.01, f["vz"] * 0.01)
            s.sample = Sample(seq, geo, vel, now, self._origin)
        elif name == "HEARTBEAT":
            if msg.component_id != 1:
                return
            s.autopilot = int(f["autopilot"])
            self.autopilot = autopilot_for(s.autopilot)
            s.armed = bool(int(f["base_mode"]) & _ARMED_FLAG)
            s.mode = self.autopilot.mode_name(int(f["custom_mode"]))
        elif name == "EXTENDED_SYS_STATE":
            s.landed_state = int(f["landed_state"])
        elif name == "SYS_STATUS":
            present = int(f["onboard_control_sensors_present"])
            health = int(f["onboard_control_sensors_health"])
            s.sensors_ok = (health & present & _HEALTH_BASIC) == (present & _HEALTH_BASIC)
            s.gps_ok = bool(health & _SENSOR_GPS) or not present & _SENSOR_GPS
            s.armable = bool(health & _PREARM)
            if int(f["battery_remaining"]) >= 0:
                s.battery = int(f["battery_remaining"]) / 100.0
        elif name == "HOME_POSITION":
            s.home = (f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)
        elif name == "STATUSTEXT":
            s.statustexts.append(str(f.get("text", "")))
        if self._record is not None:
            self._record((time.time_ns() // 1000, msg.system_id, msg.component_id, name, f))

    # -- commands ------------------------------------------------------------------------------
    async def _call(self, what: str, fn: Callable[[], T], within: float) -> T:
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(within):
                return await loop.run_in_executor(self._executor, fn)
        except TimeoutError:
            raise FlightError(f"{what} timed out after {within:g} s", vehicle=self.name) from None
        except FlightError:
            raise
        except Exception as e:  # ActionError, OffboardError, ParamError: one line, named
            raise FlightError(f"{what} failed: {_reason(e)}", vehicle=self.name) from e

    async def wait_ready(self, within: float) -> None:
        """Connected, sensors and GPS healthy, armable, home set, landed state known."""
        end = time.monotonic() + within
        while True:
            s = self.state
            missing = [
                what
                for what, ok in (
                    ("telemetry", s.link_age() < 2.0),
                    ("sensors healthy", s.sensors_ok),
                    ("global position", s.gps_ok and s.sample is not None),
                    ("home position", s.home is not None),
                    ("landed state", s.landed_state != 0),
                    ("armable", s.armable),
                )
                if not ok
            ]
            if not missing:
                ok = await self._call("health check", self._telemetry.health_all_ok, 5.0)
                if ok:
                    return
                missing = ["MAVSDK health_all_ok"]
            if time.monotonic() > end:
                raise FlightError(
                    f"not ready within {within:g} s: no {', no '.join(missing)}", vehicle=self.name
                )
            await asyncio.sleep(0.1)

    async def set_params(self, params: Sequence[tuple[str, float, bool]]) -> None:
        for name, value, is_int in params:
            call: Callable[[], Any] = (
                functools.partial(self._param.set_param_int, name, int(value))
                if is_int
                else functools.partial(self._param.set_param_float, name, float(value))
            )
            await self._call(f"set {name}", call, 5.0)

    async def request_position_rate(self, hz: float) -> None:
        await self._call("position rate", lambda: self._telemetry.set_rate_position(float(hz)), 5.0)

    async def arm(self) -> None:
        await self._call("arming", self._action.arm, 10.0)
        await self._until(lambda s: s.armed, 5.0, "armed (HEARTBEAT)")

    async def takeoff(self, altitude: float) -> None:
        await self._call(
            "setting take-off altitude",
            lambda: self._action.set_takeoff_altitude(float(altitude)),
            5.0,
        )
        await self._call("take-off", self._action.takeoff, 10.0)

    async def start_offboard(self) -> None:
        """Stream zero velocity for :data:`OFFBOARD_PRIME_S`, then switch; wait for the mode."""
        self.send_velocity((0.0, 0.0, 0.0), 0.0)
        end = time.monotonic() + OFFBOARD_PRIME_S
        while time.monotonic() < end:
            await asyncio.sleep(0.05)
            self.send_velocity(self.last_setpoint, self._yaw)
        await self._call("offboard start", self._offboard.start, 10.0)
        self.offboard_started = True
        await self._until(
            lambda s: s.mode == self.autopilot.commanded_mode, 5.0, "offboard mode (HEARTBEAT)"
        )

    _yaw = 0.0

    def send_velocity(self, ned: tuple[float, float, float], yaw_deg: float) -> None:
        """Hand one velocity setpoint (NED m/s, yaw degrees clockwise from north) to MAVSDK.

        Non-blocking; safe from any thread. MAVSDK re-sends the last one at 20 Hz.
        """
        from mavsdk.plugins.offboard import VelocityNedYaw

        self.last_setpoint = ned
        self._yaw = yaw_deg
        self._offboard.set_velocity_ned(VelocityNedYaw(ned[0], ned[1], ned[2], yaw_deg))
        self.setpoints_sent += 1

    def emergency_zero(self) -> None:
        """Zero velocity now, from any thread (the watchdog's)."""
        with contextlib.suppress(Exception):
            self.send_velocity((0.0, 0.0, 0.0), self._yaw)

    def emergency_hold(self) -> None:
        """Blocking HOLD from any thread (the watchdog's); errors are swallowed."""
        with contextlib.suppress(Exception):
            self._action.hold()

    async def hold(self) -> None:
        """Autopilot HOLD (stops MAVSDK's setpoint re-sending if offboard was ours)."""
        if self.offboard_started:
            self.offboard_started = False
            with contextlib.suppress(FlightError):
                await self._call("offboard stop", self._offboard.stop, 5.0)
                if self.state.mode == "HOLD":
                    return
        await self._call("hold", self._action.hold, 5.0)

    async def land(self) -> None:
        await self._call("land", self._action.land, 5.0)
        self.offboard_started = False

    async def disarm(self) -> None:
        await self._call("disarm", self._action.disarm, 5.0)

    async def _until(self, pred: Callable[[VehicleState], bool], within: float, what: str) -> None:
        end = time.monotonic() + within
        while not pred(self.state):
            if time.monotonic() > end:
                raise FlightError(f"no {what} within {within:g} s", vehicle=self.name)
            await asyncio.sleep(0.05)

    # -- lifetime ------------------------------------------------------------------------------
    async def __aenter__(self) -> MavsdkVehicleLink:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Leave the vehicle safe: in the air and still ours → zero velocity, then HOLD."""
        s = self.state
        if s.armed and s.in_air and s.mode == self.autopilot.commanded_mode:
            self.emergency_zero()
            loop = asyncio.get_running_loop()
            job = loop.run_in_executor(self._executor, self.emergency_hold)
            # Shielded: a second cancellation still leaves the HOLD command in flight.
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(asyncio.shield(job), EXIT_COMMAND_TIMEOUT_S)
        self.close()

    def close(self) -> None:
        for h in self._subs:
            with contextlib.suppress(Exception):
                self._direct.unsubscribe_message(h)
        self._subs.clear()


def _reason(e: BaseException) -> str:
    result = getattr(e, "result", None)
    name = getattr(result, "name", None)
    return str(name).lower().replace("_", " ") if name else (str(e) or type(e).__name__)


class MavsdkFleet:
    """One ``Mavsdk`` for the whole fleet, one connection per vehicle.

    ``async with MavsdkFleet(origin, controller_id, [(name, system_id, url), ...]) as fleet``
    connects, waits until every system id is heard and connected (``connect_timeout``), and
    gives ``fleet.links`` in the order asked. Leaving it leaves every link (each vehicle
    holding if in the air under offboard) and destroys the ``Mavsdk``.
    """

    def __init__(
        self,
        origin: Origin,
        controller_system_id: int,
        vehicles: Sequence[tuple[str, int, str]],
        *,
        connect_timeout: float = 20.0,
        record: Callable[[Record], None] | None = None,
        quiet: bool = True,
    ) -> None:
        self.origin = origin
        self.controller_system_id = controller_system_id
        self.vehicles = list(vehicles)
        self.connect_timeout = connect_timeout
        self.record = record
        self.quiet = quiet
        # Commands of every vehicle at once, plus the planner-free helpers.
        self.executor = ThreadPoolExecutor(
            max_workers=max(8, 2 * len(self.vehicles) + 4), thread_name_prefix="mavsdk"
        )
        self.links: list[MavsdkVehicleLink] = []
        self.warnings: deque[str] = deque(maxlen=50)
        self._mavsdk: Any = None

    async def __aenter__(self) -> MavsdkFleet:
        from mavsdk.asyncio import Configuration, Mavsdk

        if self.quiet:
            from mavsdk import logging as mlog

            def on_log(level: Any, message: str, file: str | None, line: int) -> bool:
                if int(level) >= 2:
                    self.warnings.append(message)
                return True

            mlog.log_subscribe(on_log)
        self._mavsdk = Mavsdk(Configuration.create_manual(self.controller_system_id, 191, True))
        try:
            for name, _sid, url in self.vehicles:
                try:
                    await self._mavsdk.add_any_connection(url)
                except Exception as e:
                    raise FlightError(f"cannot open {url}: {e}", vehicle=name) from e
            await self._discover()
        except BaseException:
            await self._close()
            raise
        return self

    async def _discover(self) -> None:
        wanted = {sid: name for name, sid, _ in self.vehicles}
        found: dict[int, Any] = {}
        end = time.monotonic() + self.connect_timeout
        while len(found) < len(wanted):
            for system in await self._mavsdk.get_systems():
                sid = await system.get_system_id()
                if sid in wanted and sid not in found and await system.is_connected():
                    found[sid] = system
            if len(found) == len(wanted):
                break
            if time.monotonic() > end:
                missing = [wanted[s] for s in wanted if s not in found]
                raise FlightError(
                    f"no heartbeat from {', '.join(missing)} within {self.connect_timeout:g} s "
                    f"(system ids {[s for s in wanted if s not in found]})"
                )
            await asyncio.sleep(0.1)
        for name, sid, _ in self.vehicles:
            link = MavsdkVehicleLink(name, found[sid], self.origin, self.executor, self.record)
            self.links.append(await link.__aenter__())

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self._close()

    async def _close(self) -> None:
        try:
            # Every vehicle at once: each exit may wait for a HOLD acknowledgement.
            await asyncio.gather(
                *(link.__aexit__(None, None, None) for link in self.links), return_exceptions=True
            )
        finally:
            if self._mavsdk is not None:
                self._mavsdk.destroy()
                self._mavsdk = None
            if self.quiet:
                from mavsdk import logging as mlog

                mlog.log_unsubscribe()
            self.executor.shutdown(wait=False, cancel_futures=True)
