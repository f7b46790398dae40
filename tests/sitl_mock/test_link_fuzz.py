"""60,000 random and mutated datagrams at a flying vehicle's link: it keeps flying and answering,
counts every bad frame, and none of them is a mock error."""

from __future__ import annotations

import random
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Mode
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import HOLD_MODE, Client, raw_takeoff

N_DATAGRAMS = 60_000
BURST = 250


def corpus(rng: random.Random) -> list[bytes]:
    """Valid packets: harmless ones for the vehicle, and dangerous ones for another system."""
    mav = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    f = rng.uniform
    out: list[bytes] = []
    for _ in range(200):
        msgs = [
            mav.heartbeat_encode(
                rng.randrange(256), rng.randrange(256), 0, rng.randrange(2**32), 0
            ),
            mav.timesync_encode(0, rng.randrange(2**62)),
            mav.param_request_read_encode(1, 1, b"NOPE_%d" % rng.randrange(99), -1),
            mav.command_long_encode(99, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0),
            mav.command_long_encode(1, 1, rng.randrange(1000, 60000), 0, *[f(-1e9, 1e9)] * 7),
            mav.command_int_encode(77, 1, 5, 192, 0, 0, 0, 0, 0, 0, 1, 2, f(-1e3, 1e3)),
            mav.set_mode_encode(42, 1, 6 << 16),
            mav.param_set_encode(42, 1, b"MIS_TAKEOFF_ALT", 0.0, 9),
            mav.set_position_target_local_ned_encode(
                0, 9, 1, 1, 0x9C7, 0, 0, 0, f(-99, 99), f(-99, 99), 9.0, 0, 0, 0, 0, 0
            ),
            mav.manual_control_encode(1, 0, 0, 0, 0, 0),
        ]
        for m in msgs:
            out.append(m.pack(mav))
    return out


def mutate(rng: random.Random, valid: list[bytes]) -> bytes:
    r = rng.random()
    p = bytearray(rng.choice(valid))
    if r < 0.25:  # flip a few bytes: the CRC almost never survives
        for _ in range(rng.randint(1, 4)):
            p[rng.randrange(len(p))] = rng.randrange(256)
        return bytes(p)
    if r < 0.4:  # truncate
        return bytes(p[: rng.randrange(len(p))])
    if r < 0.5:  # lie about the length / set the signed flag
        p[1] = rng.randrange(256)
        if rng.random() < 0.5 and p[0] == 0xFD:
            p[2] |= 1
        return bytes(p)
    if r < 0.6:  # several packets and junk in one datagram
        parts = [rng.choice(valid) for _ in range(rng.randint(2, 5))]
        parts.insert(rng.randrange(len(parts)), rng.randbytes(rng.randint(1, 40)))
        return b"".join(parts)
    if r < 0.7:  # MAVLink 1 start byte with random rest
        return b"\xfe" + rng.randbytes(rng.randint(0, 300))
    if r < 0.8:  # unknown message id with a plausible frame
        p[7:10] = rng.randrange(60000, 2**24).to_bytes(3, "little")
        return bytes(p)
    if r < 0.9:
        return rng.choice(valid)  # valid, for someone else or harmless
    return rng.randbytes(rng.randint(0, 512))  # garbage, including empty datagrams


@pytest.mark.timeout(90)
def test_fuzz_vehicle_keeps_flying_and_answering(
    mock_fleet: FleetFactory, raw_client: Client
) -> None:
    fleet = mock_fleet(1, config=VehicleConfig.fast())
    c = raw_client(fleet.base_port)
    raw_takeoff(c, fleet)
    rng = random.Random(20241214)
    valid = corpus(rng)
    target = fleet.vehicle(1).address
    live = fleet.fleet.link(1).stats  # read without the lock: one int, a pacing hint only
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fuzz:
        t0 = time.monotonic()
        for i in range(N_DATAGRAMS):
            fuzz.sendto(mutate(rng, valid), target)
            if i % BURST == BURST - 1:
                # pace to the vehicle's loop so the kernel's socket buffer never overflows
                c.poll(0.0002)
                deadline = time.monotonic() + 2.0
                while live.rx_datagrams < i + 1 - BURST and time.monotonic() < deadline:
                    time.sleep(0.0005)
        elapsed = time.monotonic() - t0
    c.poll(0.5)
    s = fleet.stats(1)
    print(
        f"\nfuzz: {N_DATAGRAMS} datagrams in {elapsed:.1f} s; vehicle read {s.rx_datagrams}: "
        f"malformed {s.rx_malformed}, unknown id {s.rx_unknown}, other target "
        f"{s.rx_other_target}, accepted {s.rx_packets} (unhandled {s.rx_unhandled}); "
        f"dropped total {s.dropped}"
    )
    assert s.rx_datagrams >= 0.99 * N_DATAGRAMS, "every datagram reached the vehicle's loop"
    assert s.rx_malformed > 0.3 * N_DATAGRAMS
    assert s.rx_unknown > 0.05 * N_DATAGRAMS
    assert s.rx_other_target > 0.02 * N_DATAGRAMS
    assert fleet.fleet.errors == []

    st = fleet.state(1)
    assert st.armed and st.in_air and st.mode is Mode.HOLD
    assert st.position_ned[2] == pytest.approx(-st.params["MIS_TAKEOFF_ALT"], abs=0.1)
    assert st.params["MIS_TAKEOFF_ALT"] == 5.0, "the foreign PARAM_SET was ignored"
    mark = len(c.received)
    c.send(c.mav.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT", 1.0, since=mark)
    assert c.command(1, 21) == 0  # and it still obeys: land
    c.wait_for("HEARTBEAT", lambda m: m.custom_mode != HOLD_MODE, 1.0, since=mark)
