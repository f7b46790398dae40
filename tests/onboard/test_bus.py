"""The peer bus: what a companion sends is standard MAVLink 2 that an independent parser
reads as documented, what it hears is recognised by (system id, companion component), and
anything else is ignored; the transport carries reports over real UDP on loopback."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.errors import UsageError
from apf_mav.mavlink import point_to_enu
from apf_mav.mavlink.frames import offset_geodetic
from apf_mav.mission import Origin
from apf_mav.onboard.bus import (
    COMPANION_COMPONENT,
    OwnReport,
    PeerBus,
    PeerDecoder,
    PeerEncoder,
    PeerTable,
    Phase,
    parse_bus_url,
)
from sitl_mock.ports import free_base_port
from sitl_mock.radio import RadioProcess
from tests.support.paths import ROOT

ORIGIN = Origin(lat=47.397742, lon=8.545594, alt=488.0)
GEO = (47.3978, 8.5457, 496.25)
REPORT = OwnReport(Phase.MISSION, True, 2, GEO, (1.25, -0.5, 0.3))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _parse(packets: list[bytes]) -> list[object]:
    """Packets through a plain pymavlink parser (no code of the bus)."""
    mav = mavlink.MAVLink(None)
    out: list[object] = []
    for p in packets:
        out.extend(mav.parse_buffer(p) or [])
    return out


def test_a_report_is_standard_mavlink2_under_the_vehicles_id_and_component_191() -> None:
    msgs = _parse(PeerEncoder(4).encode(REPORT))
    names = [m.get_type() for m in msgs]  # type: ignore[attr-defined]
    assert names == ["GLOBAL_POSITION_INT", "HEARTBEAT", "EXTENDED_SYS_STATE"]
    for m in msgs:
        assert (m.get_srcSystem(), m.get_srcComponent()) == (4, 191)  # type: ignore[attr-defined]
        assert m.get_header().mlen > 0  # type: ignore[attr-defined]
    pos, hb, ext = msgs
    assert (pos.lat, pos.lon, pos.alt) == (473978000, 85457000, 496250)  # type: ignore[attr-defined]
    assert (pos.vx, pos.vy, pos.vz) == (125, -50, 30)  # type: ignore[attr-defined]
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER  # type: ignore[attr-defined]
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID  # type: ignore[attr-defined]
    assert hb.custom_mode == 6  # type: ignore[attr-defined]
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # type: ignore[attr-defined]
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE  # type: ignore[attr-defined]
    assert ext.landed_state == 2  # type: ignore[attr-defined]


def test_sequence_numbers_count_up() -> None:
    enc = PeerEncoder(2)
    seqs = [m.get_seq() for m in _parse(enc.encode(REPORT) + enc.encode(REPORT))]  # type: ignore[attr-defined]
    assert seqs == list(range(6))


@pytest.mark.parametrize(
    ("phase", "status"),
    [
        (Phase.BOOT, mavlink.MAV_STATE_BOOT),
        (Phase.READY, mavlink.MAV_STATE_STANDBY),
        (Phase.AT_START, mavlink.MAV_STATE_ACTIVE),
        (Phase.ABORTING, mavlink.MAV_STATE_CRITICAL),
    ],
)
def test_health_is_the_heartbeats_system_status(phase: Phase, status: int) -> None:
    report = OwnReport(phase, False, 1, None, (0.0, 0.0, 0.0))
    (hb, _ext) = _parse(PeerEncoder(1).encode(report))  # no fix: no position
    assert hb.system_status == status  # type: ignore[attr-defined]
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # type: ignore[attr-defined]


def test_an_abort_carries_its_reason_and_the_table_keeps_it() -> None:
    """The reason comes before the heartbeat that announces the abort: a peer's failsafe
    that sees ABORTING between two datagrams has heard why already."""
    reason = "f3: link lost (no telemetry for 1.0 s); leader lost: followers hold"
    report = OwnReport(Phase.ABORTING, True, 2, GEO, (0, 0, 0), reason=reason)
    packets = PeerEncoder(3).encode(report)
    texts = [m for m in _parse(packets) if m.get_type() == "STATUSTEXT"]  # type: ignore[attr-defined]
    assert len(texts) == 2
    first, second = texts
    for text in texts:
        assert text.severity == mavlink.MAV_SEVERITY_CRITICAL  # type: ignore[attr-defined]
    assert first.id == second.id != 0  # type: ignore[attr-defined]
    assert (first.chunk_seq, second.chunk_seq) == (0, 1)  # type: ignore[attr-defined]
    table = PeerTable([3], ORIGIN)
    dec = PeerDecoder([3])
    for p in packets:
        for pm in dec.feed(p):
            table.apply(pm)
        if table.phases[3] is Phase.ABORTING:
            assert table.states[3].statustexts and table.states[3].statustexts[-1] == reason
    assert table.phases[3] is Phase.ABORTING
    assert table.states[3].mode == "ABORTING"
    assert table.states[3].statustexts[-1] == reason


def test_round_trip_through_the_table() -> None:
    clock = Clock()
    table = PeerTable([2, 5], ORIGIN, clock=clock)
    dec = PeerDecoder([2, 5])
    for p in PeerEncoder(5).encode(REPORT):
        for pm in dec.feed(p):
            table.apply(pm)
    s = table.states[5]
    assert table.phases == {2: Phase.BOOT, 5: Phase.MISSION}
    assert table.heard == {2: False, 5: True}
    assert s.armed and s.landed_state == 2 and s.in_air and s.mode == "FLYING"
    assert s.last_heard == 100.0
    assert s.sample is not None
    assert s.sample.geodetic == pytest.approx(GEO, abs=1e-7)
    assert s.sample.velocity_ned == pytest.approx((1.25, -0.5, 0.3))
    assert table.states[2].sample is None and math.isinf(table.states[2].last_heard)


def test_only_mission_peers_on_the_companion_component_are_heard() -> None:
    dec = PeerDecoder([2, 3])
    stranger = PeerEncoder(9).encode(REPORT)  # a system the mission does not name
    autopilot = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)  # peer 2's autopilot
    hb = mavlink.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3).pack(autopilot)
    other = mavlink.MAVLink(None, srcSystem=3, srcComponent=COMPANION_COMPONENT)
    param = mavlink.MAVLink_param_request_list_message(1, 1).pack(other)  # not a bus kind
    heard = [pm for p in [*stranger, hb, param] for pm in dec.feed(p)]
    assert heard == []
    assert dec.ignored == 5
    assert [pm.system_id for p in PeerEncoder(3).encode(REPORT) for pm in dec.feed(p)] == [3] * 3


def test_damaged_bytes_are_counted_not_fatal() -> None:
    dec = PeerDecoder([2])
    good = PeerEncoder(2).encode(REPORT)[1]
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # CRC
    assert dec.feed(bytes(bad)) == []
    assert dec.feed(b"\x00\x01garbage") == []
    assert dec.bad >= 1
    assert [pm.name for pm in dec.feed(good)] == ["HEARTBEAT"]


def test_aborting_is_sticky_against_a_late_heartbeat() -> None:
    table = PeerTable([2], ORIGIN)
    dec = PeerDecoder([2])
    enc = PeerEncoder(2)
    aborting = enc.encode(OwnReport(Phase.ABORTING, True, 2, None, (0, 0, 0), "x"))
    late = enc.encode(OwnReport(Phase.MISSION, True, 2, None, (0, 0, 0)))
    for p in aborting + late:
        for pm in dec.feed(p):
            table.apply(pm)
    assert table.phases[2] is Phase.ABORTING


def test_an_unknown_phase_is_not_acted_on() -> None:
    table = PeerTable([2], ORIGIN)
    dec = PeerDecoder([2])
    mav = mavlink.MAVLink(None, srcSystem=2, srcComponent=COMPANION_COMPONENT)
    hb = mavlink.MAVLink_heartbeat_message(18, 8, 1, 77, 4, 3).pack(mav)
    for pm in dec.feed(hb):
        table.apply(pm)
    assert table.phases[2] is Phase.BOOT
    assert table.states[2].last_heard > -math.inf  # but it was heard


def test_refresh_carries_a_position_forward_by_its_velocity_up_to_the_horizon() -> None:
    clock = Clock()
    table = PeerTable([2], ORIGIN, clock=clock)
    dec = PeerDecoder([2])
    v_ned = (2.0, -1.0, 0.5)
    for p in PeerEncoder(2).encode(OwnReport(Phase.MISSION, True, 2, GEO, v_ned)):
        for pm in dec.feed(p):
            table.apply(pm)
    raw = np.array(point_to_enu(ORIGIN, *table.raw[2].geodetic))
    seq0 = table.states[2].sample.seq  # type: ignore[union-attr]
    v_enu = np.array([-1.0, 2.0, -0.5])
    for dt, expect in ((0.0, 0.0), (0.3, 0.3), (0.8, 0.8), (5.0, 1.0)):
        clock.t = 100.0 + dt
        table.refresh(horizon=1.0)
        s = table.states[2].sample
        assert s is not None and s.seq > seq0
        moved = np.array(point_to_enu(ORIGIN, *s.geodetic)) - raw
        np.testing.assert_allclose(moved, v_enu * expect, atol=2e-3)
        assert s.received == 100.0  # its age stays the news's age


@pytest.mark.parametrize(
    ("url", "problem"),
    [
        ("udp://127.0.0.1:1", "expected udpin://"),
        ("udpout://127.0.0.1", "expected udpin://"),
        ("udpout://127.0.0.1:x", "port 'x' is not a number"),
        ("udpout://127.0.0.1:70000", "out of 1..65535"),
    ],
)
def test_bad_urls_are_one_line_errors(url: str, problem: str) -> None:
    with pytest.raises(UsageError, match=problem) as e:
        parse_bus_url(url, "--peers")
    assert str(e.value).startswith(f"--peers {url!r}") and "\n" not in str(e.value)


async def test_two_buses_hear_each_other_over_udp_loopback() -> None:
    base = free_base_port(2)
    a_rep = OwnReport(Phase.AT_START, True, 2, GEO, (0.5, 0.0, 0.0))
    b_rep = OwnReport(Phase.READY, False, 1, (47.3979, 8.5458, 490.0), (0.0, 0.0, 0.0))
    a = PeerBus(1, [2], ORIGIN, f"udpin://127.0.0.1:{base}", [f"udpout://127.0.0.1:{base + 1}"],
                0.05, lambda: a_rep, horizon=1.0)  # fmt: skip
    b = PeerBus(2, [1], ORIGIN, f"udpin://127.0.0.1:{base + 1}", [f"udpout://127.0.0.1:{base}"],
                0.05, lambda: b_rep, horizon=1.0)  # fmt: skip
    async with a, b:
        await asyncio.sleep(0.4)
    assert a.table.phases[2] is Phase.READY and b.table.phases[1] is Phase.AT_START
    assert b.table.states[1].armed and not a.table.states[2].armed
    assert b.table.raw[1].geodetic == pytest.approx(GEO, abs=1e-7)
    assert a.sent >= 3 * 6  # ~8 periods of 3 messages


async def test_a_port_in_use_is_a_one_line_error() -> None:
    base = free_base_port(1)
    url, peer = f"udpin://127.0.0.1:{base}", [f"udpout://127.0.0.1:{base}"]
    a = PeerBus(1, [2], ORIGIN, url, peer, 0.05, lambda: REPORT, horizon=1.0)
    async with a:
        b = PeerBus(1, [2], ORIGIN, url, peer, 0.05, lambda: REPORT, horizon=1.0)
        with pytest.raises(UsageError, match=f"--bus {url}"):
            async with b:
                pass


async def test_a_publisher_that_fails_says_why() -> None:
    base = free_base_port(1)

    def broken() -> OwnReport:
        raise RuntimeError("no report")

    bus = PeerBus(1, [2], ORIGIN, f"udpin://127.0.0.1:{base}", [f"udpout://127.0.0.1:{base}"],
                  0.05, broken, horizon=1.0)  # fmt: skip
    async with bus:
        await asyncio.sleep(0.1)
    assert bus.error == "RuntimeError: no report"


def test_broadcast_addressing_inside_a_network_namespace_of_its_own() -> None:
    """Two companions on a veth network in a namespace this test creates (nothing leaves
    it): each publishes only to the broadcast address, hears the other, ignores itself."""
    probe = Path(__file__).with_name("broadcast_probe.py")
    try:
        proc = subprocess.run(
            ["unshare", "-n", sys.executable, str(probe)],
            capture_output=True, text=True, timeout=60, cwd=ROOT,
        )  # fmt: skip
    except FileNotFoundError:
        pytest.skip("no unshare(1)")
    if proc.returncode != 0 and "unshare" in proc.stderr:
        pytest.skip(f"cannot create a network namespace: {proc.stderr.strip()[:200]}")
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["a_heard"] == {"2": int(Phase.MISSION), "3": int(Phase.BOOT)}
    assert got["b_heard"] == {"1": int(Phase.AT_START), "3": int(Phase.BOOT)}
    assert got["a_ignored"] > 0 and got["b_ignored"] > 0  # its own, looped back


def test_a_message_overtaken_on_the_network_is_dropped() -> None:
    enc = PeerEncoder(2)
    early = enc.encode(OwnReport(Phase.AIRBORNE, True, 2, GEO, (0, 0, 0)))
    later = enc.encode(OwnReport(Phase.OFFBOARD, True, 2, GEO, (0, 0, 0)))
    table = PeerTable([2], ORIGIN)
    dec = PeerDecoder([2])
    for p in later + early:  # the earlier period arrives last
        for pm in dec.feed(p):
            table.apply(pm)
    assert table.phases.get(2) is Phase.OFFBOARD
    assert dec.late == len(early)
    for _ in range(100):  # the 8-bit sequence wraps: still in order
        for p in enc.encode(OwnReport(Phase.AT_START, True, 2, GEO, (0, 0, 0))):
            for pm in dec.feed(p):
                table.apply(pm)
    assert table.phases.get(2) is Phase.AT_START
    assert dec.late == len(early)


def test_messages_of_one_period_overtaking_each_other_are_all_kept() -> None:
    enc = PeerEncoder(2)
    position, heartbeat, landed = enc.encode(OwnReport(Phase.MISSION, True, 2, GEO, (0, 0, 0)))
    dec = PeerDecoder([2])
    got = [pm.name for p in (landed, heartbeat, position) for pm in dec.feed(p)]
    assert got == ["EXTENDED_SYS_STATE", "HEARTBEAT", "GLOBAL_POSITION_INT"]
    assert dec.late == 0


def test_a_peers_clock_is_the_one_measured_over_the_fastest_round_trip() -> None:
    """Queueing only lengthens a round trip, and skews its offset: the fastest one counts.
    A position is never taken as measured after it arrived."""
    clock = Clock()
    table = PeerTable([2], ORIGIN, clock=clock)
    dec = PeerDecoder([2])
    for p in PeerEncoder(2, clock=lambda: 40.0).encode(REPORT):  # stamped 0 s, its clock
        for pm in dec.feed(p):
            table.apply(pm)
    assert table.measured_at(2) is None  # its clock not known yet
    for trip, shift in ((0.5, 99.0), (0.2, 99.7), (0.9, 98.0), (3.0, 90.0)):  # 3 s: ignored
        table.clock_sample(2, trip, shift)
    assert table.measured_at(2) == pytest.approx(99.7)
    table.clock_sample(2, 0.1, 150.0)  # a clock that would put it after its arrival (100)
    assert table.measured_at(2) == 100.0


def _moving(t: float) -> tuple[float, float, float]:
    """A peer flying east at 4 m/s: where it is at time ``t`` (monotonic s)."""
    return offset_geodetic(GEO, (0.0, 4.0 * (t % 1000.0), 0.0))


async def test_over_a_slow_radio_a_position_is_carried_from_when_it_was_measured() -> None:
    """Through the mock radio at 0.25 s each way, a peer's position arrives ~0.3 s old (its
    autopilot's sample 0.05 s old when published): carried forward only from its arrival it
    is ~1.2 m behind the peer at 4 m/s; from when it was measured (the peer's clock known by
    TIMESYNC) within 0.2 m."""
    base = free_base_port(4)
    nodes = [(base, base + 1), (base + 2, base + 3)]  # (radio in, radio out) per companion

    def report() -> OwnReport:
        sampled = time.monotonic() - 0.05
        return OwnReport(Phase.MISSION, True, 2, _moving(sampled), (0.0, 4.0, 0.0),
                         sampled=sampled)  # fmt: skip

    still = OwnReport(Phase.MISSION, True, 2, GEO, (0.0, 0.0, 0.0))
    with RadioProcess.start(nodes, latency=0.25):
        a, b = (
            PeerBus(sid, [peer], ORIGIN, f"udpin://127.0.0.1:{out}",
                    [f"udpout://127.0.0.1:{into}"], 0.05, what, horizon=1.0)
            for sid, peer, (into, out), what in ((1, 2, nodes[0], report),
                                                 (2, 1, nodes[1], lambda: still))
        )  # fmt: skip
        async with a, b:
            await asyncio.sleep(2.5)  # two TIMESYNC rounds, 0.5 s each
            b.table.refresh(horizon=1.0)
            now = time.monotonic()
            seen = b.table.states[1].sample
            raw = b.table.raw[1]
    assert seen is not None and b.table.measured_at(1) is not None
    truth = np.array(point_to_enu(ORIGIN, *_moving(now)))
    error = np.linalg.norm(np.array(point_to_enu(ORIGIN, *seen.geodetic)) - truth)
    from_arrival = np.array(point_to_enu(ORIGIN, *raw.geodetic)) + np.array(
        [4.0 * (now - raw.received), 0.0, 0.0]
    )
    assert error < 0.2, error
    assert np.linalg.norm(from_arrival - truth) > 0.8  # what it was before
