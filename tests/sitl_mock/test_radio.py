"""The mock radio: its routing rule (loss from a seeded RNG, latency, partitions) and the
relay process over real UDP loopback, partitioned and healed while it runs."""

from __future__ import annotations

import random
import socket
import time

import pytest

from sitl_mock.ports import free_base_port
from sitl_mock.radio import Radio, RadioProcess


def test_every_other_node_hears_a_datagram_and_the_sender_does_not() -> None:
    radio = Radio(4, latency=0.2)
    assert sorted(radio.route(1)) == [(0.2, 0), (0.2, 2), (0.2, 3)]
    assert radio.sent == [0, 1, 0, 0] and radio.delivered == [1, 0, 1, 1]


def test_loss_drops_about_that_share_of_copies() -> None:
    radio = Radio(2, loss=0.2, rng=random.Random(1234))
    got = sum(len(radio.route(0)) for _ in range(5000))
    assert 0.77 < got / 5000 < 0.83
    assert radio.lost[1] + radio.delivered[1] == 5000


def test_jitter_stays_within_its_bounds_and_never_goes_negative() -> None:
    radio = Radio(2, latency=0.05, jitter=0.1, rng=random.Random(7))
    delays = [radio.route(0)[0][0] for _ in range(2000)]
    assert min(delays) == 0.0 and 0.14 < max(delays) <= 0.15


def test_a_partition_cuts_across_groups_and_heals() -> None:
    radio = Radio(4)
    radio.partition([[0], [1, 2]])  # node 3 in no group: cut off
    assert radio.route(0) == []
    assert [d for _, d in radio.route(1)] == [2]
    assert radio.route(3) == []
    radio.control('{"heal": true}')
    assert len(radio.route(3)) == 3
    with pytest.raises(ValueError, match=r"node 5 out of 0\.\.3"):
        radio.partition([[5]])


def _listen(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.settimeout(0.05)
    return s


def _heard(sock: socket.socket, within: float) -> list[tuple[bytes, float]]:
    out = []
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            data = sock.recv(2048)
        except TimeoutError:
            continue
        out.append((data, time.monotonic()))
    return out


def test_the_relay_delays_and_partitions_over_udp() -> None:
    base = free_base_port(6)
    nodes = [(base + k, base + 3 + k) for k in range(3)]
    outs = [_listen(o) for _, o in nodes]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with RadioProcess.start(nodes, latency=0.2) as radio:
            sent = time.monotonic()
            tx.sendto(b"hello", ("127.0.0.1", nodes[0][0]))
            h1, h2 = _heard(outs[1], 0.6), _heard(outs[2], 0.1)
            assert [d for d, _ in h1] == [b"hello"] and [d for d, _ in h2] == [b"hello"]
            assert 0.18 <= h1[0][1] - sent < 0.45  # the latency, and not much more
            assert _heard(outs[0], 0.1) == []  # never back to the sender
            radio.partition([[0], [1, 2]])
            time.sleep(0.3)  # the control line is read by the radio's own thread
            tx.sendto(b"cut", ("127.0.0.1", nodes[0][0]))
            tx.sendto(b"inside", ("127.0.0.1", nodes[1][0]))
            assert [d for d, _ in _heard(outs[2], 0.5)] == [b"inside"]
            assert _heard(outs[1], 0.1) == []
            radio.heal()
            time.sleep(0.3)
            tx.sendto(b"again", ("127.0.0.1", nodes[0][0]))
            assert [d for d, _ in _heard(outs[1], 0.5)] == [b"again"]
        stats = radio.stats
        assert stats is not None
        assert stats["sent"] == [3, 1, 0] and stats["cut"][1] == 1 and stats["cut"][2] == 1
    finally:
        tx.close()
        for s in outs:
            s.close()
