"""One vehicle as the flight sees it: the :class:`VehicleLink` contract and the live
:class:`VehicleState` behind it.

The flight talks to every vehicle through :class:`VehicleLink` only; its MAVSDK 4
implementation is :mod:`~apf_mav.flight.mavsdk_link`, and nothing else imports mavsdk.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Protocol

from apf_mav.mavlink import Autopilot, Param, point_to_enu
from apf_mav.mavlink.autopilot import VehicleView
from apf_mav.mavlink.protocol import LANDED_IN_AIR
from apf_mav.mission import Origin

__all__ = ["POLL_S", "Record", "Sample", "VehicleLink", "VehicleState", "poll_until"]

#: How often waits on a vehicle's state look at it (s).
POLL_S = 0.05
#: How an autopilot's STATUSTEXT names the check that failed (PX4, ArduPilot).
SPECIFIC_REASONS = ("Preflight Fail", "PreArm", "Arm:")
#: STATUSTEXT's text field: a text this long may continue in the next chunk (same id).
STATUSTEXT_CHUNK = 50


@dataclass(frozen=True, slots=True)
class Sample:
    """One position sample as received: geodetic (lat °, lon °, alt m AMSL), NED velocity,
    when it arrived (``time.monotonic()``). ``enu`` converts it (the flight converts the
    whole fleet's samples at once with
    :func:`~apf_mav.mavlink.frames.geodetic_to_enu`; MAVSDK's threads never do)."""

    seq: int
    geodetic: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    received: float
    origin: Origin

    @property
    def enu(self) -> tuple[float, float, float]:
        return point_to_enu(self.origin, *self.geodetic)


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
    custom_mode: int = -1  # the HEARTBEAT's, as the autopilot numbers it
    system_status: int = 0  # MAV_STATE of the HEARTBEAT (3 standby, 4 active, 5 critical)
    last_heard: float = -math.inf  # monotonic time of the last message of any kind
    statustexts: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    texts_heard: int = 0  # STATUSTEXTs received so far (the deque keeps the last 20)
    _chunks: tuple[int, list[str]] | None = None  # (id, parts) of a text still arriving

    def hear_text(self, text: str, text_id: int = 0) -> None:
        """One STATUSTEXT message: a whole text, or a chunk of a longer one (``text_id`` ≠ 0,
        complete with its first chunk shorter than the field). Texts are kept stripped
        (PX4 ends the ones it also sends as events with a tab)."""
        text = text.rstrip("\x00")
        if self._chunks is not None and self._chunks[0] != text_id:
            self._keep("".join(self._chunks[1]))  # its closing chunk never came
            self._chunks = None
        if text_id == 0:
            self._keep(text)
            return
        if self._chunks is None:
            self._chunks = (text_id, [])
        self._chunks[1].append(text)
        if len(text.encode()) < STATUSTEXT_CHUNK:
            self._keep("".join(self._chunks[1]))
            self._chunks = None

    def _keep(self, text: str) -> None:
        self.statustexts.append(text.strip())
        self.texts_heard += 1

    @property
    def in_air(self) -> bool:
        return self.landed_state in LANDED_IN_AIR

    def link_age(self, now: float | None = None) -> float:
        return (time.monotonic() if now is None else now) - self.last_heard

    def said_since(self, count: int) -> str | None:
        """The latest STATUSTEXT if any came after the first ``count`` (see texts_heard)."""
        if self.texts_heard > count and self.statustexts:
            return self.statustexts[-1]
        return None

    def reason_since(self, count: int) -> str | None:
        """The autopilot's most specific word since the first ``count`` STATUSTEXTs: its
        own check that failed ("Preflight Fail: …", "PreArm: …", "Arm: …") over the generic
        line that follows it; else the latest."""
        new = min(self.texts_heard - count, len(self.statustexts))
        if new <= 0:
            return None
        texts = list(self.statustexts)[-new:]
        specific = [t for t in texts if t.startswith(SPECIFIC_REASONS)]
        return (specific or texts)[-1]

    def reasons_since(
        self, count: int, most: int = 3, *, specific_only: bool = False
    ) -> list[str]:
        """The autopilot's own failed checks since the first ``count`` STATUSTEXTs, each
        once, in the order last said (at most ``most``, the latest kept); else its latest
        text, if any (none with ``specific_only``). PX4 says a failing check when it starts
        failing, or when a ground station connects: a vehicle not ready may have said why
        only once."""
        new = min(self.texts_heard - count, len(self.statustexts))
        if new <= 0:
            return []
        texts = list(self.statustexts)[-new:]
        specific = [t for t in texts if t.startswith(SPECIFIC_REASONS)]
        if not specific:
            return [] if specific_only else texts[-1:]
        last = {t: i for i, t in enumerate(specific)}
        return sorted(last, key=last.__getitem__)[-most:]

    def view(self) -> VehicleView:
        """What an autopilot needs of this state (see :class:`~apf_mav.mavlink.Autopilot`)."""
        return VehicleView(self.mode, self.armed, self.landed_state, self.system_status)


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
    #: seconds spent in this link's telemetry callbacks (parsing, state, recording)
    telemetry_s: float
    flies_itself: bool
    """Another process commands the vehicle (a peer's companion): its setpoints are
    computed here but not sent, so the barrier does not hold it jointly with ours."""

    async def wait_ready(self, within: float) -> None: ...
    async def set_params(self, params: Sequence[Param]) -> None: ...
    async def request_rates(self, position_hz: float) -> None: ...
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


async def poll_until(done: Callable[[], bool], within: float, period: float = POLL_S) -> bool:
    """Wait until ``done()`` is true, looking every ``period`` s; False if it is not within
    ``within`` s. Vehicle states are written by MAVSDK's threads, which cannot set an
    asyncio event: the waits poll."""
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(within):
            while not done():  # noqa: ASYNC110 (polled: see the docstring)
                await asyncio.sleep(period)
            return True
    return False
