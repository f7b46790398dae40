"""The flight's .tlog writer, read back by pymavlink's own reader."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from apf_mav.logs.reader import read_log
from apf_mav.logs.tlog import TlogWriter
from tests.support.tlog import tlog_messages


@pytest.mark.timeout(10)
def test_tlog_roundtrip_and_mavutil_reads_it(tmp_path: Path) -> None:
    path = tmp_path / "f.tlog"
    with TlogWriter(path, 245) as log:
        fields = {"lat": 473977420, "lon": 85455940, "alt": 488000, "relative_alt": 0,
                  "time_boot_ms": 1020, "vx": 1, "vy": 2, "vz": 3, "hdg": 0}  # fmt: skip
        assert log.write_fields(1_000_000, 2, 1, "GLOBAL_POSITION_INT", fields)
        assert log.write_fields(1_000_001, 2, 1, "STATUSTEXT", {"severity": 6, "text": "hi"})
        assert not log.write_fields(1_000_002, 2, 1, "NO_SUCH_MESSAGE", {})
        log.setpoint(2, (1.0, 2.0, -0.5), 0.25)
        log.debug_vect("apf2", 1.0, 2.0, 3.0)
        log.named_value("min_sep", 2.5)
        log.statustext("x" * 120)
    got = list(tlog_messages(path))
    kinds = [(m.get_type(), m.get_srcSystem()) for _, m in got]
    assert kinds[:2] == [("GLOBAL_POSITION_INT", 2), ("STATUSTEXT", 2)]
    assert ("SET_POSITION_TARGET_LOCAL_NED", 245) in kinds
    assert sum(k == ("STATUSTEXT", 245) for k in kinds) == 3  # 120 characters: 3 chunks
    assert got[0][0] == 1_000_000 and got[0][1].lat == 473977420 and got[0][1].vz == 3
    sp = next(m for _, m in got if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    assert (sp.vx, sp.vy, sp.vz, sp.type_mask, sp.target_system) == (1.0, 2.0, -0.5, 0x9C7, 2)
    conn = mavutil.mavlink_connection(str(path))  # what mavlogdump.py uses
    try:
        seen = []
        while (m := conn.recv_match()) is not None:
            seen.append(m.get_type())
    finally:
        conn.close()
    assert seen.count("GLOBAL_POSITION_INT") == 1 and "DEBUG_VECT" in seen


def test_a_chunked_statustext_never_has_id_0(tmp_path: Path) -> None:
    """Id 0 means "not chunked": a long text written when the record count is a multiple
    of 65536 must still be joinable."""
    path = tmp_path / "ids.tlog"
    with TlogWriter(path, 245) as log:
        log.records = 65536 * 3
        log.statustext("y" * 60)
    ids = {m.id for _, m in tlog_messages(path) if m.get_type() == "STATUSTEXT"}
    assert len(ids) == 1 and 0 not in ids, ids


def test_a_text_split_inside_a_character_reads_back_whole(tmp_path: Path) -> None:
    """Chunks are cut every 50 bytes, so a UTF-8 character may straddle two of them: the
    reader joins a text's bytes before decoding it (decoding each chunk lost both halves)."""
    path = tmp_path / "utf8.tlog"
    text = "a" * 49 + "τ ≈ 1.12 s, ρ₀ 2 m — the barrier's lag"
    assert len(text.encode()[:50].decode("utf-8", "replace")) == 50  # 'τ' is cut in two
    fields = {"lat": 470000000, "lon": 80000000, "alt": 500000, "relative_alt": 0,
              "time_boot_ms": 1000, "vx": 0, "vy": 0, "vz": 0, "hdg": 0}  # fmt: skip
    with TlogWriter(path, 245) as log:
        # the writer stamps its own records with the wall clock: a position beside them
        log.write_fields(int(time.time() * 1e6), 1, 1, "GLOBAL_POSITION_INT", fields)
        log.statustext(text)
        log.statustext("ünï")  # one chunk, not ASCII
    said = [s.text for s in read_log(path, origin=(47.0, 8.0, 500.0)).statustexts]
    assert said == [text, "ünï"]
