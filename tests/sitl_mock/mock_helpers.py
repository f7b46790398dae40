"""Helpers for the mock's tests: a raw pymavlink ground station, a MAVSDK fleet connector,
PX4's mode numbers as a client reads them, a mission with obstacles. The fixtures are in
``conftest.py``."""

from __future__ import annotations

import asyncio
import math
import socket
import time
from collections.abc import AsyncGenerator, AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any, Protocol, TypeVar

from mavsdk.asyncio import Configuration, Mavsdk, System
from mavsdk.component_type import ComponentType
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.testing import MockFleet

__all__ = [
    "HOLD_MODE",
    "LAND_MODE",
    "OFFBOARD_MODE",
    "PREARM",
    "RTL_MODE",
    "TWO_AND_OBSTACLES",
    "Client",
    "RawClient",
    "close_to",
    "mavsdk_fleet",
    "raw_takeoff",
    "until",
]

GCS_ID = 245
GCS_COMP = 190


class RawClient:
    """A blocking pymavlink ground station on 127.0.0.1:port (what udpin:// does)."""

    def __init__(self, port: int, system_id: int = GCS_ID) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=GCS_COMP)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.received: list[Any] = []
        self.last_setpoint = 0.0

    def close(self) -> None:
        self.sock.close()

    def poll(self, duration: float) -> list[Any]:
        """Receive for ``duration`` s; returns (and records) the messages."""
        out: list[Any] = []
        end = time.monotonic() + duration
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.sock.settimeout(min(left, 0.05))
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            self.peer = addr
            now = time.monotonic()
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    m._received = now  # monotonic s, for the streams' timing
                    out.append(m)
        self.received += out
        return out

    def wait_for(
        self,
        mtype: str,
        cond: Callable[[Any], bool] = lambda m: True,
        timeout: float = 5.0,
        since: int | None = None,
    ) -> Any:
        """The first matching message; with ``since`` (an index into :attr:`received`) also
        those already received from there on."""
        if since is not None:
            for m in self.received[since:]:
                if m.get_type() == mtype and cond(m):
                    return m
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for m in self.poll(0.05):
                if m.get_type() == mtype and cond(m):
                    return m
        raise AssertionError(f"no {mtype} matching within {timeout} s")

    def connect(self, timeout: float = 5.0, *, gcs: bool = True) -> None:
        """Wait for the vehicle's HEARTBEAT; ``gcs``: then send a ground station's HEARTBEAT
        (as the controller does; PX4 sends STATUSTEXT only to one)."""
        self.wait_for("HEARTBEAT", timeout=timeout)
        if gcs:
            self.heartbeat()

    def texts(self, since: int = 0) -> list[str]:
        """The STATUSTEXT texts received (from index ``since`` of :attr:`received`), each
        chunk as it came."""
        return [m.text for m in self.received[since:] if m.get_type() == "STATUSTEXT"]

    def send(self, msg: Any) -> None:
        assert self.peer is not None, "no peer yet: call connect() first"
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def heartbeat(self, mav_type: int = mavlink.MAV_TYPE_GCS) -> None:
        self.send(self.mav.heartbeat_encode(mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def command(
        self, target: int, cmd: int, *params: float, timeout: float = 2.0, expect_ack: bool = True
    ) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(target, 1, cmd, 0, *p))
        if not expect_ack:
            return None
        ack = self.wait_for("COMMAND_ACK", lambda m: m.command == cmd, timeout)
        return int(ack.result)

    def set_mode(self, target: int, main: int, sub: int = 0) -> int | None:
        return self.command(target, 176, 1.0, float(main), float(sub))

    def velocity(self, target: int, vn: float, ve: float, vd: float, frame: int = 1) -> None:
        self.last_setpoint = time.monotonic()
        self.send(
            self.mav.set_position_target_local_ned_encode(
                0, target, 1, frame, 0x9C7, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0.0, 0
            )
        )

    def stream(
        self, target: int, v: tuple[float, float, float], rate: float, seconds: float
    ) -> None:
        """Send velocity setpoints at ``rate`` Hz for ``seconds`` (receiving meanwhile)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.velocity(target, *v)
            self.poll(1.0 / rate)


#: What the ``raw_client`` fixture yields: a client bound to a port.
Client = Callable[[int], RawClient]


class AnyFleet(Protocol):
    @property
    def urls(self) -> list[str]: ...
    @property
    def system_ids(self) -> list[int]: ...


@asynccontextmanager
async def mavsdk_fleet(
    fleet: AnyFleet, within: float = 15.0, *, gcs: bool = True
) -> AsyncIterator[tuple[Mavsdk, dict[int, System]]]:
    """One Mavsdk with a connection per vehicle; yields it and the systems by system id.

    ``gcs``: MAVSDK as a ground station (system 245, component 190, HEARTBEAT type
    MAV_TYPE_GCS), as the controller connects; else its manual identity 245/190 (type 0).
    """
    if gcs:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    else:
        config = Configuration.create_manual(GCS_ID, GCS_COMP, True)
    m = Mavsdk(config)
    try:
        for url in fleet.urls:
            await m.add_any_connection(url)
        want = set(fleet.system_ids)
        systems: dict[int, System] = {}
        async with asyncio.timeout(within):
            while True:
                for s in await m.get_systems():
                    sid = await s.get_system_id()
                    if sid in want and await s.is_connected():
                        systems[sid] = s
                if set(systems) == want:
                    break
                await asyncio.sleep(0.1)
        yield m, systems
    finally:
        m.destroy()


def close_to(a: float, b: float, tol: float) -> bool:
    return math.isfinite(a) and abs(a - b) <= tol


T = TypeVar("T")


async def until(
    gen: AsyncGenerator[T, None], pred: Callable[[T], bool], within: float, what: str
) -> T:
    """The first item of ``gen`` satisfying ``pred``; closes the subscription either way."""
    try:
        async with asyncio.timeout(within):
            async for item in gen:
                if pred(item):
                    return item
    except TimeoutError:
        raise AssertionError(f"timed out after {within} s waiting for {what}") from None
    finally:
        await gen.aclose()
    raise AssertionError(f"subscription ended while waiting for {what}")


# PX4's custom_mode numbers, written out: the tests check the mock's own table against them.
HOLD_MODE = (4 << 16) | (3 << 24)
LAND_MODE = (4 << 16) | (6 << 24)
RTL_MODE = (4 << 16) | (5 << 24)
OFFBOARD_MODE = 6 << 16
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


#: A mission: two vehicles with their own homes 4 m apart, a cylinder whose surface is 6 m
#: north of the leader, a cone far away; the vehicles' radius is 0.25 m.
TWO_AND_OBSTACLES = """
version: 1
name: crash
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
vehicles:
  - {id: leader, role: leader, start: [0, 0, 5], home: [0, 0], system_id: 1}
  - {id: f1, role: follower, start: [-4, 0, 5], home: [-4, 0], system_id: 2}
obstacles:
  - {type: cylinder, center: [0, 8], radius: 2.0, height: 30.0}
  - {type: cone, center: [40, 40], radius: 5.0, height: 20.0}
planner: {vehicle_radius: 0.25}
"""


def raw_takeoff(client: RawClient, fleet: MockFleet, sid: int = 1, *, settle: bool = True) -> None:
    """Connect as a ground station, wait armable, arm, take off (PX4), wait for AUTO.LOITER
    and (``settle``) then for the take-off height (PX4 switches NAV_MC_ALT_RAD below it)."""
    client.connect()
    fleet.wait_ready()
    assert client.command(sid, 400, 1.0) == 0
    assert client.command(sid, 22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
    client.wait_for("HEARTBEAT", lambda m: m.custom_mode == HOLD_MODE, 10)
    assert fleet.state(sid).in_air
    if not settle:
        return
    alt = fleet.state(sid).params["MIS_TAKEOFF_ALT"]
    fleet.wait_for(lambda f: -f.state(sid).position_ned[2] > alt - 0.05, 3.0, "take-off height")
