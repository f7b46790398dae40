"""The MAVSDK 4 implementation of :class:`~apf_mav.flight.link.VehicleLink`.

:class:`MavsdkFleet` owns the one ``Mavsdk`` of the whole fleet (one connection per
vehicle, systems told apart by ``get_system_id()``, docs/design.md §5) and hands out a
:class:`MavsdkVehicleLink` per vehicle.

Threads. MAVSDK calls back on its own threads; the callbacks here only parse the message
fields and assign immutable values (a tuple per position sample), so the event loop and the
watchdog thread read a consistent :class:`VehicleState` without locks. Blocking MAVSDK calls
(arm, takeoff, mode changes, parameters) run in an executor sized for the fleet, so that 50
vehicles' commands never queue in front of each other; velocity setpoints are a
non-blocking C call (≈ 2 µs, measured) and are made directly, from the loop or from the
watchdog thread.

Frames. Positions come from GLOBAL_POSITION_INT (lat, lon, alt AMSL) converted to the
mission's ENU frame, never from a vehicle's own local NED frame (each has its own origin).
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
from contextlib import AsyncExitStack
from types import TracebackType
from typing import Any, TypeVar

from apf_mav.errors import CommandError, FlightError, FlightTimeoutError, NotReadyError
from apf_mav.flight.link import POLL_S, Record, Sample, VehicleState, poll_until
from apf_mav.mavlink import PX4, Autopilot, Param, autopilot_for
from apf_mav.mavlink.protocol import (
    CONTROLLER_COMPONENT,
    HOME_POSITION,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    SENSOR_GPS,
    SENSOR_HEALTH_BASIC,
    SENSOR_PREARM_CHECK,
)
from apf_mav.mission import Origin

__all__ = ["RECORDED", "MavsdkFleet", "MavsdkVehicleLink"]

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

#: Seconds the setpoint stream flows before the switch to offboard (PX4 wants > 2 Hz first).
OFFBOARD_PRIME_S = 1.0
#: Seconds a best-effort safety command (hold, land) may take on a link's exit.
EXIT_COMMAND_TIMEOUT_S = 3.0
#: Telemetry older than this (s) does not count as "heard" for readiness.
READY_TELEMETRY_AGE_S = 2.0
#: How long a refused command waits for the autopilot to say why (STATUSTEXT), in s.
REASON_WAIT_S = 0.5
#: How long a vehicle not armable at the ready timeout is asked why (s), at most.
WHY_NOT_ARMABLE_S = 3.0
#: Arming is retried this long (s), every ARM_RETRY_PERIOD_S, while the refusal is a
#: passing one.
ARM_RETRY_S = 15.0
ARM_RETRY_PERIOD_S = 1.0
#: A mode asked for and not yet reported is asked for again after this long (s).
MODE_RETRY_S = 2.0
#: Parameters: each call's timeout (s), and how close a read-back must be (relative).
PARAM_TIMEOUT_S = 5.0
PARAM_TOLERANCE = 1e-4
#: EXTENDED_SYS_STATE (landed state) rate asked for (Hz).
LANDED_STATE_HZ = 5.0
#: MAV_CMD_DO_SET_MODE.
MAV_CMD_DO_SET_MODE = 176
#: MAV_CMD_REQUEST_MESSAGE (of HOME_POSITION): ArduCopter sends HOME_POSITION
#: once, when home is set (and at every arming), and otherwise only when asked, so a
#: companion that connects later has it only by asking, and an ask can be lost; it is asked
#: for every HOME_RETRY_S (s) while missing, once the vehicle's GPS is healthy.
MAV_CMD_REQUEST_MESSAGE = 512
HOME_RETRY_S = 2.0
#: MAV_CMD_RUN_PREARM_CHECKS: PX4 and ArduCopter answer with their failing checks
#: (STATUSTEXT "Preflight Fail: …" / "PreArm: …").
MAV_CMD_RUN_PREARM_CHECKS = 401
#: The autopilot's component id; HEARTBEATs of others (a camera, a gimbal) are not its mode.
AUTOPILOT_COMPONENT = 1


class MavsdkVehicleLink:
    """:class:`VehicleLink` over one MAVSDK ``System``; built by :class:`MavsdkFleet`."""

    def __init__(
        self,
        name: str,
        system: Any,
        origin: Origin,
        executor: ThreadPoolExecutor,
        record: Callable[[Record], None] | None = None,
        controller: tuple[int, int] = (245, CONTROLLER_COMPONENT),
    ) -> None:
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.param import Param as ParamPlugin
        from mavsdk.plugins.telemetry import Telemetry

        self.name = name
        self.system = system
        raw = system._system
        self.system_id = int(raw.get_system_id())
        self.state = VehicleState(self.system_id)
        self.autopilot: Autopilot = PX4  # until the first HEARTBEAT says otherwise
        self._origin = origin
        self._executor = executor
        self._record = record
        self._controller = controller
        self._action = Action(raw)
        self._offboard = Offboard(raw)
        self._param = ParamPlugin(raw)
        self._direct = MavlinkDirect(raw)
        self._seq = 0
        self._lock = threading.Lock()
        self.offboard_started = False
        self.setpoints_sent = 0
        self.telemetry_s = 0.0
        self.flies_itself = False
        self.last_setpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._subs: list[Any] = []
        for name_ in RECORDED:
            self._subs.append(self._direct.subscribe_message(name_, self._on_message))
        # Only now: the telemetry plugin asks for HOME_POSITION at once, and stops asking
        # when it has it; an answer before the subscriptions would be missed here.
        self._telemetry = Telemetry(raw)

    # -- telemetry ---------------------------------------------------------------------------
    def _on_message(self, msg: Any, _user: Any) -> None:
        """MAVSDK thread: parse, update the state, hand the fields to the recorder."""
        t0 = time.perf_counter()
        try:
            self._take(msg)
        finally:
            self.telemetry_s += time.perf_counter() - t0

    def _take(self, msg: Any) -> None:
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
            if f["lat"] == 0 and f["lon"] == 0:
                # No fix yet (ArduPilot streams zeros until its GPS locks): not a place.
                return
            geo = (f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] * 1e-3)
            with self._lock:
                self._seq += 1
                seq = self._seq
            vel = (f["vx"] * 0.01, f["vy"] * 0.01, f["vz"] * 0.01)
            s.sample = Sample(seq, geo, vel, now, self._origin)
        elif name == "HEARTBEAT":
            if msg.component_id != AUTOPILOT_COMPONENT:
                return
            s.autopilot = int(f["autopilot"])
            self.autopilot = autopilot_for(s.autopilot)
            s.armed = bool(int(f["base_mode"]) & MAV_MODE_FLAG_SAFETY_ARMED)
            s.custom_mode = int(f["custom_mode"])
            s.mode = self.autopilot.mode_name(s.custom_mode)
            s.system_status = int(f["system_status"])
        elif name == "EXTENDED_SYS_STATE":
            s.landed_state = int(f["landed_state"])
        elif name == "SYS_STATUS":
            present = int(f["onboard_control_sensors_present"])
            health = int(f["onboard_control_sensors_health"])
            basic = present & SENSOR_HEALTH_BASIC
            s.sensors_ok = (health & basic) == basic
            s.gps_ok = bool(health & SENSOR_GPS) or not present & SENSOR_GPS
            s.armable = bool(health & SENSOR_PREARM_CHECK)
            if int(f["battery_remaining"]) >= 0:
                s.battery = int(f["battery_remaining"]) / 100.0
        elif name == "HOME_POSITION":
            s.home = (f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3)
        elif name == "STATUSTEXT":
            s.hear_text(str(f.get("text", "")), int(f.get("id", 0) or 0))
        if self._record is not None:
            self._record((time.time_ns() // 1000, msg.system_id, msg.component_id, name, f))

    # -- commands ------------------------------------------------------------------------------
    async def _call(self, what: str, fn: Callable[[], T], within: float) -> T:
        """Run a blocking MAVSDK call in the executor; its failure is one named line, with
        the autopilot's latest STATUSTEXT (its reason) where it said anything since."""
        loop = asyncio.get_running_loop()
        said_before = self.state.texts_heard
        try:
            async with asyncio.timeout(within):
                return await loop.run_in_executor(self._executor, fn)
        except TimeoutError:
            raise FlightTimeoutError(what, within, vehicle=self.name) from None
        except FlightError:
            raise
        except Exception as e:  # ActionError, OffboardError, ParamError: one line, named
            said = await self._reason_said(said_before)
            raise CommandError(
                what, _reason(e), vehicle=self.name, said=said, autopilot=self.autopilot.name
            ) from e

    async def _reason_said(self, count: int) -> str | None:
        """The autopilot's reason among its STATUSTEXTs after the first ``count``, waiting up
        to :data:`REASON_WAIT_S` for one (it may come just after the refusal)."""
        await poll_until(lambda: self.state.said_since(count) is not None, REASON_WAIT_S)
        return self.state.reason_since(count)

    async def wait_ready(self, within: float) -> None:
        """Ready to arm and fly: connected, sensors and GPS healthy, home set (asked for
        while missing), landed state known, in a mode it can arm in (the autopilot's
        ``arm_in_mode``, switched to here), armable there, and what the autopilot itself
        needs (ArduCopter: booted)."""
        missing = ["telemetry"]
        asked = home_asked = -math.inf
        said_before = self.state.texts_heard
        try:
            async with asyncio.timeout(within):
                while True:
                    missing = self._not_ready()
                    no_home = self.state.home is None and self.state.gps_ok
                    if no_home and time.monotonic() - home_asked > HOME_RETRY_S:
                        home_asked = time.monotonic()
                        with contextlib.suppress(CommandError):
                            await self._command_long(
                                "home position", MAV_CMD_REQUEST_MESSAGE,
                                (HOME_POSITION,),
                            )  # fmt: skip
                    arm_mode = self.autopilot.arm_in_mode
                    if self.state.custom_mode < 0:
                        missing.append("heartbeat")  # which autopilot it is, its mode
                    elif arm_mode is not None and self.state.custom_mode != arm_mode:
                        missing.append(f"{self.autopilot.mode_name(arm_mode)} mode")
                        booting = self.autopilot.not_ready(self.state.view())
                        if not booting and time.monotonic() - asked > MODE_RETRY_S:
                            asked = time.monotonic()
                            await self.set_mode(arm_mode)
                    if not missing:
                        ok = await self._call("health check", self._telemetry.health_all_ok, 5.0)
                        if ok:
                            return
                        missing = ["MAVSDK health_all_ok"]
                    await asyncio.sleep(2 * POLL_S)
        except TimeoutError:
            if "armable" in missing:  # its own word on why: asked for, not left to chance
                await self._say_why_not_armable()
            # what it said while we waited, else since we connected
            said = self.state.reasons_since(said_before) or self.state.reasons_since(0)
            raise NotReadyError(
                self.name, within, missing, said="; ".join(said) or None,
                autopilot=self.autopilot.name,
            ) from None

    def _not_ready(self) -> list[str]:
        s = self.state
        common = [
            what
            for what, ok in (
                ("telemetry", s.link_age() < READY_TELEMETRY_AGE_S),
                ("sensors healthy", s.sensors_ok),
                ("global position", s.gps_ok and s.sample is not None),
                ("home position", s.home is not None),
                ("landed state", s.landed_state != 0),
                ("armable", s.armable),
            )
            if not ok
        ]
        return self.autopilot.not_ready(s.view()) + common

    async def set_mode(self, custom_mode: int) -> None:
        """DO_SET_MODE with the autopilot's own ``custom_mode`` (a raw COMMAND_LONG: MAVSDK
        has no call for an arbitrary mode); the HEARTBEAT says whether it took."""
        main, sub = self.autopilot.mode_command(custom_mode)
        await self._command_long(
            f"mode {self.autopilot.mode_name(custom_mode)}",
            MAV_CMD_DO_SET_MODE,
            (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub),
        )

    async def _say_why_not_armable(self) -> None:
        """Ask the autopilot to run its pre-arm checks, so that it says (again) which fail:
        PX4 names a failing check when a ground station connects, a text MAVSDK may pass on
        before anyone listens, and not again while it keeps failing. The request is not
        acknowledged here and a loaded PX4 may answer late, so it is asked again, every
        :data:`REASON_WAIT_S`, until it names a failed check or :data:`WHY_NOT_ARMABLE_S`
        has passed."""
        heard = self.state.texts_heard

        def named() -> bool:
            return bool(self.state.reasons_since(heard, specific_only=True))

        end = time.monotonic() + WHY_NOT_ARMABLE_S
        while True:
            with contextlib.suppress(CommandError):
                await self._command_long("pre-arm checks", MAV_CMD_RUN_PREARM_CHECKS, ())
            if await poll_until(named, REASON_WAIT_S) or time.monotonic() >= end:
                return

    async def _command_long(self, what: str, command_id: int, params: Sequence[float]) -> None:
        """A raw COMMAND_LONG to the autopilot, ``params`` as param1.. (the rest 0), through
        MAVSDK's mavlink_direct; the answer is not awaited (its effect is watched for)."""
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        fields = {
            "target_system": self.system_id,
            "target_component": AUTOPILOT_COMPONENT,
            "command": command_id,
            "confirmation": 0,
            **{f"param{k}": (params[k - 1] if k <= len(params) else 0) for k in range(1, 8)},
        }
        command = MavlinkMessage(
            message_name="COMMAND_LONG",
            system_id=self._controller[0],
            component_id=self._controller[1],
            target_system_id=self.system_id,
            target_component_id=AUTOPILOT_COMPONENT,
            fields_json=json.dumps(fields),
        )
        await self._call(what, lambda: self._direct.send_command(command), 5.0)

    async def set_params(self, params: Sequence[Param]) -> None:
        """Set each parameter and read it back: a set that reports an error may still have
        been applied (ArduPilot), and one that reports success must have been."""
        for p in params:
            want = float(p.value)
            if p.mask is not None:
                have = await self._call(
                    f"read {p.name}", functools.partial(self._param.get_param_int, p.name), 5.0
                )
                want = float((int(have) & ~p.mask) | (int(p.value) & p.mask))
                if want == have:
                    continue
            setter: Callable[[], Any] = (
                functools.partial(self._param.set_param_int, p.name, int(want))
                if p.is_int
                else functools.partial(self._param.set_param_float, p.name, want)
            )
            getter: Callable[[], Any] = functools.partial(
                self._param.get_param_int if p.is_int else self._param.get_param_float, p.name
            )
            with contextlib.suppress(CommandError):  # judged by the read-back below
                await self._call(f"set {p.name}", setter, PARAM_TIMEOUT_S)
            got = float(await self._call(f"read {p.name}", getter, PARAM_TIMEOUT_S))
            if abs(got - want) > PARAM_TOLERANCE * max(1.0, abs(want)):
                raise CommandError(
                    f"set {p.name}", f"reads back {got:g}, not {want:g}", vehicle=self.name
                )

    async def request_rates(self, position_hz: float) -> None:
        """Positions at ``position_hz`` (the planner's rate), landed state at
        :data:`LANDED_STATE_HZ` (MAVSDK's telemetry asks for 1 Hz)."""
        await self._call(
            "position rate", lambda: self._telemetry.set_rate_position(float(position_hz)), 5.0
        )
        await self._call(
            "landed-state rate",
            lambda: self._telemetry.set_rate_landed_state(LANDED_STATE_HZ),
            5.0,
        )

    async def arm(self, within: float = ARM_RETRY_S) -> None:
        """Arm, retrying for ``within`` s while the autopilot's refusal is a passing one
        (PX4's TEMPORARILY_REJECTED after boot); the last refusal carries its reason."""
        end = time.monotonic() + within
        while True:
            try:
                await self._call("arming", self._action.arm, 10.0)
                break
            except CommandError as e:
                if time.monotonic() > end or not self.autopilot.retry_refusal(e.reason, e.said):
                    raise
            await asyncio.sleep(ARM_RETRY_PERIOD_S)
        await self._until(lambda s: s.armed, 5.0, "arming (armed in HEARTBEAT)")

    async def takeoff(self, altitude: float) -> None:
        """Take off to ``altitude`` m above home: the autopilot's take-off parameter was set
        in preflight (PX4), or the altitude goes with the command (ArduCopter)."""
        if self.autopilot.takeoff_altitude_param is None:
            await self._call(
                "setting take-off altitude",
                lambda: self._action.set_takeoff_altitude(float(altitude)),
                5.0,
            )
        await self._call("take-off", self._action.takeoff, 10.0)

    async def start_offboard(self) -> None:
        """Stream zero velocity for :data:`OFFBOARD_PRIME_S`, then switch; wait for the mode."""
        self.send_velocity((0.0, 0.0, 0.0), 0.0)
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(OFFBOARD_PRIME_S):
                while True:
                    await asyncio.sleep(POLL_S)
                    self.send_velocity(self.last_setpoint, self._yaw)
        await self._call("offboard start", self._offboard.start, 10.0)
        self.offboard_started = True
        await self._until(
            lambda s: s.mode == self.autopilot.commanded_mode,
            5.0,
            "offboard start (mode in HEARTBEAT)",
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
                if self.state.mode == self.autopilot.hold_mode:
                    return
        await self._call("hold", self._action.hold, 5.0)

    async def land(self) -> None:
        await self._call("land", self._action.land, 5.0)
        self.offboard_started = False

    async def disarm(self) -> None:
        await self._call("disarm", self._action.disarm, 5.0)

    async def _until(self, pred: Callable[[VehicleState], bool], within: float, what: str) -> None:
        if not await poll_until(lambda: pred(self.state), within):
            raise FlightTimeoutError(what, within, vehicle=self.name)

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
        self._stack = AsyncExitStack()

    async def __aenter__(self) -> MavsdkFleet:
        async with AsyncExitStack() as stack:
            stack.push_async_callback(self._shutdown)
            mavsdk = self._open()
            stack.callback(mavsdk.destroy)
            for name, _sid, url in self.vehicles:
                try:
                    await mavsdk.add_any_connection(url)
                except Exception as e:
                    raise FlightError(f"cannot open {url}: {e}", vehicle=name) from e
            systems = await self._discover(mavsdk)
            # Links leave (each vehicle made safe) before the Mavsdk is destroyed; all at once
            # on the way out, since each exit may wait for a HOLD acknowledgement.
            stack.push_async_callback(self._leave_links)
            for name, sid, _ in self.vehicles:
                system = systems[sid]
                self.links.append(
                    MavsdkVehicleLink(
                        name,
                        system,
                        self.origin,
                        self.executor,
                        self.record,
                        (self.controller_system_id, CONTROLLER_COMPONENT),
                    )
                )
            self._stack = stack.pop_all()
        return self

    def _open(self) -> Any:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

        if self.quiet:
            from mavsdk import logging as mlog

            def on_log(level: Any, message: str, file: str | None, line: int) -> bool:
                if int(level) >= 2:
                    self.warnings.append(message)
                return True

            mlog.log_subscribe(on_log)
        # A ground station's identity under the mission's controller id: autopilots send
        # their reasons (STATUSTEXT) to ground stations only (PX4), and ArduPilot's GCS
        # failsafe watches this system id's heartbeat (docs/design.md §5).
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        config.system_id = self.controller_system_id
        config.component_id = CONTROLLER_COMPONENT
        return Mavsdk(config)

    async def _discover(self, mavsdk: Any) -> dict[int, Any]:
        wanted = {sid: name for name, sid, _ in self.vehicles}
        found: dict[int, Any] = {}
        try:
            async with asyncio.timeout(self.connect_timeout):
                while len(found) < len(wanted):
                    for system in await mavsdk.get_systems():
                        sid = await system.get_system_id()
                        if sid in wanted and sid not in found and await system.is_connected():
                            found[sid] = system
                    if len(found) < len(wanted):
                        await asyncio.sleep(2 * POLL_S)
        except TimeoutError:
            missing = [s for s in wanted if s not in found]
            raise FlightTimeoutError(
                "connection",
                self.connect_timeout,
                detail=f"no heartbeat from {', '.join(wanted[s] for s in missing)}, "
                f"system ids {missing}",
            ) from None
        return found

    async def _leave_links(self) -> None:
        await asyncio.gather(
            *(link.__aexit__(None, None, None) for link in self.links), return_exceptions=True
        )

    async def _shutdown(self) -> None:
        if self.quiet:
            from mavsdk import logging as mlog

            mlog.log_unsubscribe()
        self.executor.shutdown(wait=False, cancel_futures=True)

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self._stack.aclose()
