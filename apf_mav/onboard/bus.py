"""The peer bus: what one companion computer tells the others, as standard MAVLink 2.

Each companion publishes, under its vehicle's system id and component
:data:`COMPANION_COMPONENT` (191, MAV_COMP_ID_ONBOARD_COMPUTER), once per publish period:

- ``GLOBAL_POSITION_INT``: its vehicle's position (lat, lon, alt AMSL) and NED velocity, as
  its autopilot last reported them. Global, not LOCAL_POSITION_NED: every autopilot has its
  own local origin, and the flight never mixes local frames (docs/design.md §2);
- ``HEARTBEAT``: type MAV_TYPE_ONBOARD_CONTROLLER (18), autopilot MAV_AUTOPILOT_INVALID
  (8, so no reader takes it for a vehicle); ``base_mode`` CUSTOM_MODE_ENABLED, plus
  SAFETY_ARMED while its vehicle is armed; ``custom_mode`` its flight :class:`Phase`;
  ``system_status`` its health: BOOT before its autopilot is ready, STANDBY ready on the
  ground, ACTIVE flying, CRITICAL aborting;
- ``EXTENDED_SYS_STATE``: its vehicle's landed state (the take-off and landing barriers);
- ``TIMESYNC``: once every :data:`TIMESYNC_PERIOD_S` a request (``tc1`` 0, ``ts1`` its
  clock), which every peer answers at once (``tc1`` its clock, ``ts1`` echoed). From the
  round trip each companion knows each peer's clock (the offset measured over the fastest
  of the last :data:`TIMESYNC_SAMPLES` round trips, half of it taken as the way there, as
  NTP does), so the GLOBAL_POSITION_INT's ``time_boot_ms`` — when the publisher's autopilot
  reported that position, on the publisher's clock — says how old the position is when it
  arrives: the radio's latency included, not only the time since it arrived;
- while aborting, ``STATUSTEXT`` (CRITICAL) with the reason, every period (up to four
  50-byte chunks sharing an ``id``, as MAVLink 2 chunks long texts).

Peers are recognised by (system id, :data:`COMPANION_COMPONENT`): the autopilots share the
system ids, so their own traffic on the same network is not a peer's. Messages from system
ids the mission does not name, from this vehicle itself, or of other kinds are ignored.

The codec (:class:`PeerEncoder`, :class:`PeerDecoder`) and the table of what was heard
(:class:`PeerTable`) are pure; :class:`PeerBus` is the asyncio UDP transport.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from types import TracebackType
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import UsageError
from apf_mav.flight.link import Sample, VehicleState
from apf_mav.mavlink.frames import offset_geodetic
from apf_mav.mavlink.protocol import (
    MAV_AUTOPILOT_INVALID,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
)
from apf_mav.mission import Origin

__all__ = [
    "COMPANION_COMPONENT",
    "MAV_TYPE_ONBOARD_CONTROLLER",
    "TIMESYNC_PERIOD_S",
    "TIMESYNC_SAMPLES",
    "OwnReport",
    "PeerBus",
    "PeerDecoder",
    "PeerEncoder",
    "PeerTable",
    "Phase",
    "check_bus",
    "parse_bus_url",
]

#: MAV_COMP_ID_ONBOARD_COMPUTER: the component id every companion publishes under.
COMPANION_COMPONENT = 191
#: MAV_TYPE_ONBOARD_CONTROLLER: a companion's HEARTBEAT type.
MAV_TYPE_ONBOARD_CONTROLLER = 18
#: MAV_STATE values of the HEARTBEAT's ``system_status``.
MAV_STATE_BOOT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 1, 3, 4, 5
#: STATUSTEXT severity of an abort's reason (MAV_SEVERITY_CRITICAL).
SEVERITY_CRITICAL = 2
#: Bytes of a STATUSTEXT's text field, and the most chunks an abort's reason is sent in.
TEXT_BYTES = 50
TEXT_CHUNKS = 4
#: How often a companion asks its peers' clocks (s).
TIMESYNC_PERIOD_S = 1.0
#: The round trips kept per peer: the fastest one's offset is the peer's clock.
TIMESYNC_SAMPLES = 16
#: A round trip longer than this (s) measures no clock (a reply to a request long gone).
TIMESYNC_MAX_RTT_S = 2.0
#: The last requests whose replies are waited for (at TIMESYNC_PERIOD_S apart: longer ago
#: than TIMESYNC_MAX_RTT_S).
TIMESYNC_PENDING = 4


class Phase(IntEnum):
    """A companion's flight phase, the HEARTBEAT's ``custom_mode`` on the peer bus.

    In the order a flight passes them; :attr:`ABORTING` is sticky and comes after all."""

    BOOT = 0  # connected, its autopilot not ready yet
    READY = 1  # its autopilot ready, on the ground
    ARMED = 2
    AIRBORNE = 3  # taken off, at its take-off altitude
    OFFBOARD = 4  # under its companion's setpoints, forming up
    AT_START = 5  # at its mission start, waiting for the leader
    MISSION = 6
    ARRIVED = 7  # the formation arrived; on_arrival under way
    ABORTING = 8  # on_abort under way

    @property
    def health(self) -> int:
        """The HEARTBEAT's ``system_status`` (MAV_STATE) for this phase."""
        if self is Phase.BOOT:
            return MAV_STATE_BOOT
        if self in (Phase.READY, Phase.ARMED):
            return MAV_STATE_STANDBY
        if self is Phase.ABORTING:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE


@dataclass(frozen=True, slots=True)
class OwnReport:
    """What a companion publishes of itself, once per period."""

    phase: Phase
    armed: bool
    landed_state: int
    geodetic: tuple[float, float, float] | None  # lat °, lon °, alt m AMSL; None: no fix yet
    velocity_ned: tuple[float, float, float]
    reason: str | None = None  # why it aborts (sent while aborting)
    sampled: float | None = None  # when the position arrived from the autopilot (the
    # encoder's clock); None: now


class PeerEncoder:
    """Encodes one companion's reports (system id ``system_id``, component 191); its
    messages' times are ``clock``'s (``time.monotonic`` unless a test injects its own)
    since the encoder was made (:attr:`boot`)."""

    def __init__(self, system_id: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.system_id = system_id
        self.clock = clock
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=COMPANION_COMPONENT)
        self.boot = clock()
        self._texts = 0  # STATUSTEXTs sent: the ids of chunked ones

    def now_ns(self) -> int:
        """This companion's clock for TIMESYNC: ns since :attr:`boot`."""
        return int((self.clock() - self.boot) * 1e9)

    def timesync_request(self) -> tuple[int, bytes]:
        """A TIMESYNC request and its ``ts1``, by which its replies are known."""
        ts1 = self.now_ns()
        return ts1, self._pack(mavlink.MAVLink_timesync_message(0, ts1))

    def timesync_reply(self, ts1: int) -> bytes:
        """The answer to a peer's TIMESYNC request whose ``ts1`` it was."""
        return self._pack(mavlink.MAVLink_timesync_message(max(self.now_ns(), 1), ts1))

    def _pack(self, msg: Any) -> bytes:
        packet: bytes = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) & 0xFF
        return packet

    def encode(self, report: OwnReport) -> list[bytes]:
        """The datagrams of one period: position (with a fix), the abort's reason while
        aborting, heartbeat, landed state."""
        now = self.clock()
        out = []
        if report.geodetic is not None:
            # when the autopilot reported it: with the peers' TIMESYNC, its age on arrival
            sampled = now if report.sampled is None else min(report.sampled, now)
            boot_ms = int(max(sampled - self.boot, 0.0) * 1000) & 0xFFFFFFFF
            lat, lon, alt = report.geodetic
            vn, ve, vd = report.velocity_ned
            position = mavlink.MAVLink_global_position_int_message(
                boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                0, _cm_s(vn), _cm_s(ve), _cm_s(vd), 65535,
            )  # fmt: skip
            out.append(self._pack(position))
        # The reason before the heartbeat that says ABORTING: a peer acting on the heartbeat
        # has already heard why.
        if report.phase is Phase.ABORTING and report.reason:
            data = report.reason.encode("utf-8", "replace")[: TEXT_BYTES * TEXT_CHUNKS]
            chunks = [data[i : i + TEXT_BYTES] for i in range(0, len(data), TEXT_BYTES)]
            if len(chunks[-1]) == TEXT_BYTES:
                chunks.append(b"")  # a last chunk shorter than the field ends the text
            ident = 1 + (self._texts % 0xFFFF) if len(chunks) > 1 else 0
            self._texts += 1
            for k, chunk in enumerate(chunks):
                text = mavlink.MAVLink_statustext_message(SEVERITY_CRITICAL, chunk, ident, k)
                out.append(self._pack(text))
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED * report.armed)
        heartbeat = mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, base,
            int(report.phase), report.phase.health, 3,
        )  # fmt: skip
        out.append(self._pack(heartbeat))
        out.append(self._pack(mavlink.MAVLink_extended_sys_state_message(0, report.landed_state)))
        return out


def _cm_s(v: float) -> int:
    """m/s → cm/s, clipped to int16 (GLOBAL_POSITION_INT's velocity fields)."""
    return int(max(-32767, min(32767, round(v * 100.0))))


@dataclass(frozen=True, slots=True)
class PeerMessage:
    """One message a peer sent: its system id, the message's name and pymavlink object."""

    system_id: int
    name: str
    msg: Any


#: A sequence number this far ahead of the last one (mod 256) or more is behind it.
SEQ_WINDOW = 128
#: What the bus listens to; any other message type from a peer is ignored.
PEER_MESSAGES = frozenset(
    {"GLOBAL_POSITION_INT", "HEARTBEAT", "EXTENDED_SYS_STATE", "STATUSTEXT", "TIMESYNC"}
)


class PeerDecoder:
    """Splits datagrams into the peer messages that matter: from a system id in
    ``peers``, component :data:`COMPANION_COMPONENT`, of a kind in :data:`PEER_MESSAGES`.
    Damaged bytes are skipped and counted (:attr:`bad`), as are ignored messages
    (:attr:`ignored`).

    A message older than the last one of its kind heard from its peer (its MAVLink
    sequence number behind, within half the 8-bit circle) came late, overtaken on the
    network: it is dropped (:attr:`late`), so that a late heartbeat never moves a peer back
    a phase, nor a late position a peer back in space. By kind: a period's messages travel
    in separate datagrams, and one overtaking another of the same period is no reason to
    drop it."""

    def __init__(self, peers: Iterable[int]) -> None:
        self.peers = frozenset(peers)
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.bad = 0
        self.ignored = 0
        self.late = 0
        self._seq: dict[tuple[int, str], int] = {}  # (peer, message) -> last sequence

    def feed(self, data: bytes) -> list[PeerMessage]:
        try:
            msgs = self._mav.parse_buffer(data) or []
        except mavlink.MAVError:
            self.bad += 1
            return []
        out = []
        for m in msgs:
            name = m.get_type()
            if name == "BAD_DATA":
                self.bad += 1
                continue
            sid, comp = m.get_srcSystem(), m.get_srcComponent()
            if sid not in self.peers or comp != COMPANION_COMPONENT or name not in PEER_MESSAGES:
                self.ignored += 1
                continue
            seq, last = m.get_seq(), self._seq.get((sid, name))
            if last is not None and (seq - last) % 256 >= SEQ_WINDOW:
                self.late += 1
                continue
            self._seq[(sid, name)] = seq
            out.append(PeerMessage(sid, name, m))
        return out


#: The ``mode`` a peer's :class:`VehicleState` shows for each phase: the flight's
#: failsafes see a peer in the mission as flown ("FLYING", :class:`PeerAutopilot`'s
#: commanded mode) and an aborting one as having left it.
PHASE_MODES = {
    Phase.BOOT: "BOOT",
    Phase.READY: "STANDBY",
    Phase.ARMED: "ARMED",
    Phase.AIRBORNE: "AIRBORNE",
    Phase.OFFBOARD: "FLYING",
    Phase.AT_START: "FLYING",
    Phase.MISSION: "FLYING",
    Phase.ARRIVED: "FLYING",
    Phase.ABORTING: "ABORTING",
}


class PeerTable:
    """What was heard of each peer: a :class:`VehicleState` per system id (its position
    sample, armed, landed state, phase as ``mode``, last heard) and its :class:`Phase`.

    :meth:`refresh` carries each position forward by its velocity for the time since it
    was measured (at most ``horizon`` s): the flight plans against where a peer is now, not
    where it was a period plus the radio's latency ago. When the position was measured is
    known on this clock once the peer's clock is (:meth:`clock_sample`, from TIMESYNC);
    until then it is taken as when it arrived. The sample keeps its time of arrival, so its
    age still says how old the news is (the failsafes' link timeout).

    ``clock`` is ``time.monotonic`` unless a test injects its own."""

    def __init__(
        self,
        peers: Sequence[int],
        origin: Origin,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.origin = origin
        self.clock = clock
        self.states = {sid: VehicleState(sid, gps_ok=True) for sid in peers}
        self.phases = dict.fromkeys(peers, Phase.BOOT)
        self.heard = dict.fromkeys(peers, False)  # any heartbeat at all
        self._seq = dict.fromkeys(peers, 0)
        self.raw: dict[int, Sample] = {}  # the last position as received
        self._stamp: dict[int, float] = {}  # when it was measured, the peer's clock (s)
        # per peer, the last round trips: (round trip s, this clock − the peer's clock s)
        self._clocks: dict[int, deque[tuple[float, float]]] = {
            sid: deque(maxlen=TIMESYNC_SAMPLES) for sid in peers
        }

    def clock_sample(self, system_id: int, round_trip: float, shift: float) -> None:
        """One TIMESYNC round trip with peer ``system_id``: ``round_trip`` s, and this
        table's clock less the peer's clock, as measured over it (s)."""
        if system_id in self._clocks and 0.0 <= round_trip <= TIMESYNC_MAX_RTT_S:
            self._clocks[system_id].append((round_trip, shift))

    def measured_at(self, system_id: int) -> float | None:
        """When peer ``system_id``'s last position was measured, on this table's clock
        (never after it arrived); ``None`` before its clock is known."""
        trips, stamp = self._clocks.get(system_id), self._stamp.get(system_id)
        raw = self.raw.get(system_id)
        if not trips or stamp is None or raw is None:
            return None
        _, shift = min(trips)  # the fastest round trip's offset: the least queueing in it
        return min(stamp + shift, raw.received)

    def refresh(self, horizon: float) -> None:
        """Every peer's sample carried forward to now (see the class)."""
        now = self.clock()
        for sid, raw in self.raw.items():
            measured = self.measured_at(sid)
            dt = min(max(now - (raw.received if measured is None else measured), 0.0), horizon)
            self._seq[sid] += 1
            vn, ve, vd = raw.velocity_ned
            self.states[sid].sample = Sample(
                seq=self._seq[sid],
                geodetic=offset_geodetic(raw.geodetic, (vn * dt, ve * dt, vd * dt)),
                velocity_ned=raw.velocity_ned,
                received=raw.received,
                origin=self.origin,
            )

    def apply(self, pm: PeerMessage) -> None:
        s = self.states[pm.system_id]
        now = self.clock()
        m = pm.msg
        s.last_heard = now
        if pm.name == "GLOBAL_POSITION_INT":
            self._stamp[pm.system_id] = m.time_boot_ms / 1000.0
            self._seq[pm.system_id] += 1
            s.sample = self.raw[pm.system_id] = Sample(
                seq=self._seq[pm.system_id],
                geodetic=(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3),
                velocity_ned=(m.vx * 0.01, m.vy * 0.01, m.vz * 0.01),
                received=now,
                origin=self.origin,
            )
        elif pm.name == "HEARTBEAT":
            try:
                phase = Phase(m.custom_mode)
            except ValueError:
                return  # a phase this build does not know: not a state to act on
            self.heard[pm.system_id] = True
            if self.phases[pm.system_id] is Phase.ABORTING:
                phase = Phase.ABORTING  # sticky: a late, reordered heartbeat does not undo it
            self.phases[pm.system_id] = phase
            s.mode = PHASE_MODES[phase]
            s.armed = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            s.system_status = m.system_status
            s.custom_mode = m.custom_mode
        elif pm.name == "EXTENDED_SYS_STATE":
            s.landed_state = m.landed_state
        elif pm.name == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
            s.hear_text(text, m.id)


def parse_bus_url(url: str, what: str) -> tuple[str, str, int]:
    """``udpin://HOST:PORT`` (listen), ``udpout://HOST:PORT`` (a peer) or
    ``udpbcast://HOST:PORT`` (a broadcast address) as (scheme, host, port); ``what`` names
    the option in the one-line :class:`UsageError`."""
    scheme, sep, rest = url.partition("://")
    host, colon, port_s = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout", "udpbcast") or not colon or not host:
        raise UsageError(f"{what} {url!r}: expected udpin://, udpout:// or udpbcast://HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise UsageError(f"{what} {url!r}: port {port_s!r} is not a number") from None
    if not 0 < port < 65536:
        raise UsageError(f"{what} {url!r}: port {port} out of 1..65535")
    return scheme, host, port


def check_bus(
    listen: str, peers: Sequence[str]
) -> tuple[tuple[str, int], list[tuple[str, int]], bool]:
    """The bus's listen address, its peers' addresses and whether one is a broadcast, or a
    one-line :class:`UsageError` naming the option."""
    if not peers:
        raise UsageError("--peers: at least one peer address is needed")
    scheme, host, port = parse_bus_url(listen, "--bus")
    if scheme != "udpin":
        raise UsageError(f"--bus {listen!r}: listen with udpin://HOST:PORT")
    targets: list[tuple[str, int]] = []
    broadcast = False
    for url in peers:
        scheme, peer_host, peer_port = parse_bus_url(url, "--peers")
        if scheme == "udpin":
            raise UsageError(f"--peers {url!r}: a peer is udpout:// or udpbcast://")
        broadcast |= scheme == "udpbcast"
        targets.append((peer_host, peer_port))
    return (host, port), targets, broadcast


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, bus: PeerBus) -> None:
        self.bus = bus

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.bus.received(data)

    def error_received(self, exc: Exception) -> None:
        self.bus.send_errors += 1  # a peer not listening yet (ICMP refused): UDP goes on


class PeerBus:
    """The peer bus over UDP: listens on ``listen`` (``udpin://HOST:PORT``), publishes to
    every address of ``peers`` (``udpout://`` or ``udpbcast://``) every ``period`` s, and
    each period carries the peers' positions forward (:meth:`PeerTable.refresh`, at most
    ``horizon`` s).

    ``async with PeerBus(...) as bus``; ``report()`` gives this companion's
    :class:`OwnReport` for each period. ``table`` holds what the peers said."""

    def __init__(
        self,
        system_id: int,
        peer_ids: Sequence[int],
        origin: Origin,
        listen: str,
        peers: Sequence[str],
        period: float,
        report: Callable[[], OwnReport],
        horizon: float,
    ) -> None:
        (self._host, self._port), self._targets, self._broadcast = check_bus(listen, peers)
        self.system_id = system_id
        self.period = period
        self.report = report
        self.horizon = horizon
        self.encoder = PeerEncoder(system_id)
        self.decoder = PeerDecoder(peer_ids)
        self.table = PeerTable(peer_ids, origin)
        self.sent = 0
        self.send_errors = 0
        self._asked: deque[int] = deque(maxlen=TIMESYNC_PENDING)  # our requests' ts1
        self.error: str | None = None  # why publishing stopped, if it did
        self._transport: asyncio.DatagramTransport | None = None
        self._task: asyncio.Task[None] | None = None

    def received(self, data: bytes) -> None:
        for pm in self.decoder.feed(data):
            if pm.name == "TIMESYNC":
                self._timesync(pm)
            else:
                self.table.apply(pm)

    def _timesync(self, pm: PeerMessage) -> None:
        """Answer a peer's request at once; from a reply to one of ours, that peer's clock.
        (Every peer hears every reply: ours are known by their ``ts1``.)"""
        tc1, ts1 = int(pm.msg.tc1), int(pm.msg.ts1)
        if tc1 == 0:
            self._send([self.encoder.timesync_reply(ts1)])
        elif ts1 in self._asked:
            round_trip = (self.encoder.now_ns() - ts1) / 1e9
            offset = (tc1 - ts1) / 1e9 - round_trip / 2.0  # the peer's clock less ours
            self.table.clock_sample(pm.system_id, round_trip, self.encoder.boot - offset)

    def publish(self, ask_clocks: bool = False) -> None:
        """Send this period's report to every peer address now (and, ``ask_clocks``, a
        TIMESYNC request)."""
        packets = self.encoder.encode(self.report())
        if ask_clocks and self._transport is not None:
            ts1, request = self.encoder.timesync_request()
            self._asked.append(ts1)
            packets.append(request)
        self._send(packets)

    def _send(self, packets: Sequence[bytes]) -> None:
        if self._transport is None:
            return
        for packet in packets:
            for target in self._targets:
                try:
                    self._transport.sendto(packet, target)
                    self.sent += 1
                except OSError:
                    self.send_errors += 1

    async def _publisher(self) -> None:
        start = time.monotonic()
        k = 0
        every = max(1, round(TIMESYNC_PERIOD_S / self.period))
        try:
            while True:
                self.table.refresh(self.horizon)
                self.publish(ask_clocks=k % every == 0)
                k += 1
                await asyncio.sleep(max(0.0, start + k * self.period - time.monotonic()))
        except Exception as e:  # a bug: the flight reads it and aborts (peers lose us)
            self.error = f"{type(e).__name__}: {e}"

    async def __aenter__(self) -> PeerBus:
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self._broadcast:  # every companion listens on the broadcast port
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            sock.bind((self._host, self._port))
        except OSError as e:
            sock.close()
            raise UsageError(f"--bus udpin://{self._host}:{self._port}: {e.strerror}") from None
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        self._transport = transport
        self._task = asyncio.create_task(self._publisher())
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self._transport is not None:
            self._transport.close()
            self._transport = None
