"""MAVLink bytes (:mod:`sitl_mock.framing`): frames split and decoded, packets recorded; and
pymavlink's own tools reading the mock's stream and its .tlog."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.framing import FrameError, Packer, PacketRecorder, Unpacker, split_frames
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.vehicle import VehicleConfig


def test_split_frames_handles_junk_and_truncation() -> None:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav)
    frames, junk = split_frames(b"\x00\x01" + hb + hb[:5])
    assert frames == [hb] and junk == 2
    assert split_frames(b"") == ([], 0)
    assert split_frames(b"\xfd") == ([], 1)


def test_unpacker_tells_unknown_from_malformed() -> None:
    packer = Packer(7)
    hb = packer.pack(packer.mav.heartbeat_encode(2, 12, 0, 0, 0))
    hb2 = packer.pack(packer.mav.heartbeat_encode(2, 12, 0, 0, 0))
    assert (hb[4], hb2[4]) == (0, 1), "each packet takes the next sequence number"
    un = Unpacker()
    msg = un.decode(hb)
    assert not isinstance(msg, FrameError)
    assert msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 7
    bad_crc = hb[:-1] + bytes([hb[-1] ^ 0xFF])
    assert un.decode(bad_crc) is FrameError.MALFORMED
    unknown = hb[:7] + (60_000).to_bytes(3, "little") + hb[10:]
    assert un.decode(unknown) is FrameError.UNKNOWN_ID
    again = un.decode(hb2)
    assert not isinstance(again, FrameError), "a bad frame leaves no state behind"
    assert again.get_seq() == 1


def test_packet_recorder_writes_a_tlog_pymavlink_reads(tmp_path: Path) -> None:
    packer = Packer(3)
    path = tmp_path / "r.tlog"
    rec = PacketRecorder(str(path))
    for i in range(3):
        rec.write(1_700_000_000_000_000 + i, packer.pack(packer.mav.statustext_encode(6, b"t")))
    rec.close()
    rec.close()
    rec.write(0, b"ignored once closed")
    log = mavutil.mavlink_connection(str(path), dialect="common")
    try:
        got = [m for m in iter(log.recv_match, None)]
    finally:
        log.close()
    assert [m.get_type() for m in got] == ["STATUSTEXT"] * 3
    assert got[0]._timestamp == pytest.approx(1_700_000_000.0)


@pytest.mark.timeout(40)
def test_mavutil_reads_stream_and_tlog(tmp_path: Path, mock_fleet: FleetFactory) -> None:
    tlog = tmp_path / "mock.tlog"
    fleet = mock_fleet(1, config=VehicleConfig.fast(), tlog=tlog)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{fleet.base_port}", source_system=245, dialect="common"
    )
    try:
        hb = conn.wait_heartbeat(timeout=5)
        assert hb is not None and hb.get_srcSystem() == 1
        assert hb.get_msgbuf()[0] == 0xFD, "MAVLink 2 on the wire"
        assert conn.flightmode == "LOITER", "pymavlink decodes PX4's AUTO/LOITER"
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=3)
        assert pos is not None and abs(pos.lat / 1e7 - 47.397742) < 1e-6
        conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        pv = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert pv is not None and pv.param_value == pytest.approx(5.0)
        fleet.wait_ready()
        conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
    finally:
        conn.close()
    summary = fleet.stop()
    link = summary["vehicles"][0]["link"]

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    types: dict[str, int] = {}
    try:
        while (m := log.recv_match()) is not None:
            types[m.get_type()] = types.get(m.get_type(), 0) + 1
    finally:
        log.close()
    assert types.get("BAD_DATA", 0) == 0
    assert types["COMMAND_LONG"] == 1 and types["COMMAND_ACK"] == 1  # received and sent
    assert types["PARAM_REQUEST_READ"] == 1 and types["PARAM_VALUE"] == 1
    assert sum(types.values()) == link["tx_packets"] + link["rx_packets"]

    dump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run(
        [sys.executable, str(dump), "--types", "HEARTBEAT,COMMAND_ACK", str(tlog)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    assert "HEARTBEAT" in out and "COMMAND_ACK" in out and "autopilot : 12" in out
