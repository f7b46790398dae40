"""Several companion logs of one flight read as one: split a flight's log by who wrote each
record (one file per vehicle, as ``fly --vehicle`` writes them), read the parts together,
and get the fleet summary the whole log gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from apf_mav.cli import main
from apf_mav.errors import TelemetryError
from apf_mav.logs.reader import read_logs
from apf_mav.logs.replay import ReplaySummary, summarise
from apf_mav.logs.tlog_reader import read_tlog, read_tlogs
from apf_mav.mission import Mission
from tests.logs.synth import CONTROLLER, REPLAN_MISSION, line_log


def _source(record: bytes) -> int:
    """The system id of a MAVLink 2 record (8-byte timestamp, then the frame)."""
    assert record[8] == 0xFD
    return record[8 + 5]


def _split(tmp: Path) -> tuple[Path, list[Path]]:
    """The whole log, and its records split: vehicle 1 with the controller's, vehicle 2."""
    b = line_log()
    whole = b.save(tmp / "whole.tlog")
    one = [r for r in b.records if _source(r) in (1, CONTROLLER)]
    two = [r for r in b.records if _source(r) == 2]
    assert one and two and len(one) + len(two) == len(b.records)
    parts = [tmp / "v1.tlog", tmp / "v2.tlog"]
    parts[0].write_bytes(b"".join(one))
    parts[1].write_bytes(b"".join(two))
    return whole, parts


def _figures(s: ReplaySummary) -> list[tuple[object, ...]]:
    return [
        (v.system_id, v.samples, round(v.flight_time, 6), round(v.path_length, 6),
         round(v.max_speed, 6), v.separation, v.formation_error, v.modes)
        for v in s.vehicles
    ]  # fmt: skip


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_the_parts_read_together_give_the_whole_logs_summary(
    tmp_path: Path, order: tuple[int, int]
) -> None:
    whole, parts = _split(tmp_path)
    mission = Mission.from_dict(REPLAN_MISSION)
    merged = read_tlogs([parts[k] for k in order])
    full = read_tlog(whole)
    assert sorted(merged.vehicles) == sorted(full.vehicles) == [1, 2]
    assert merged.records == full.records and merged.skipped == 0
    for sid in (1, 2):
        np.testing.assert_array_equal(merged.vehicles[sid].t, full.vehicles[sid].t)
        np.testing.assert_array_equal(merged.vehicles[sid].position, full.vehicles[sid].position)
    assert _figures(summarise(merged, mission)) == _figures(summarise(full, mission))


def test_damage_in_one_part_is_skipped_and_counted(tmp_path: Path) -> None:
    _, parts = _split(tmp_path)
    data = bytearray(parts[1].read_bytes())
    data[200:240] = b"\xaa" * 40
    parts[1].write_bytes(bytes(data))
    log = read_logs(parts)
    assert log.skipped >= 1 and sorted(log.vehicles) == [1, 2]


def test_a_part_without_a_valid_record_is_an_error_as_alone(tmp_path: Path) -> None:
    """Before: merged as nothing, exit 0, the summary headed with the garbage file's name."""
    _, parts = _split(tmp_path)
    garbage = tmp_path / "garbage.tlog"
    garbage.write_bytes(b"\xaa" * 4000)
    with pytest.raises(TelemetryError, match=r"garbage\.tlog.*no valid record in 4000 bytes"):
        read_logs([garbage, *parts])


def test_a_ulog_is_not_merged(tmp_path: Path) -> None:
    _, parts = _split(tmp_path)
    ulg = tmp_path / "x.ulg"
    ulg.write_bytes(b"ULog\x01\x12\x35" + b"\0" * 20)
    with pytest.raises(TelemetryError, match="a ULog is read alone"):
        read_logs([parts[0], ulg])


def test_replay_takes_several_logs_and_refuses_to_stream_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, parts = _split(tmp_path)
    assert main(["replay", *map(str, parts)]) == 0
    out = capsys.readouterr().out
    assert "sys1" in out and "sys2" in out
    code = main(["replay", *map(str, parts), "--stream", "udpout:127.0.0.1:14999"])
    assert code == 2
    assert "--stream re-sends one .tlog's records: give one LOG" in capsys.readouterr().err
