"""``apf-mav replay``: the summary against hand-computed values, the outcome rules, re-planning,
CSV, plot, re-streaming and the command line."""

from __future__ import annotations

import csv
import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.cli import main
from apf_mav.cli.common import EXIT_USAGE
from apf_mav.errors import TelemetryError
from apf_mav.logs.export import stream, write_csv
from apf_mav.logs.reader import TelemetryLog, read_log
from apf_mav.logs.replan import replan
from apf_mav.logs.replay import ReplaySummary, summarise
from apf_mav.mission import Mission
from apf_mav.sim.simulate import TRAP_STEPS
from tests.logs.synth import (
    HOLD,
    LINE_MISSION,
    OFFBOARD,
    ORIGIN,
    REPLAN_MISSION,
    TlogBuilder,
    line_log,
    planned_log,
)

QUANTUM = 0.012  # GLOBAL_POSITION_INT's resolution here (m)


def _mission(d: dict[str, Any] = LINE_MISSION, **top: Any) -> Mission:
    return Mission.from_dict({**d, **top})


def _summary(b: TlogBuilder, tmp: Path, mission: Mission | None) -> ReplaySummary:
    return summarise(read_log(b.save(tmp / "x.tlog"), origin=ORIGIN), mission)


def _write_mission(tmp: Path, d: dict[str, Any]) -> Path:
    import yaml

    path = tmp / "mission.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


# --- the summary, by hand ------------------------------------------------------------------
def test_straight_line_summary_hand_computed(tmp_path: Path) -> None:
    """Leader: x = 2t, y = 0, z = 10 for 20 s. Wing: y = −4.5 (its slot is y = −4).
    Cylinder at (20, 5), r = 2: the leader passes 5 − 2 = 3 m from it, the wing
    9.5 − 2 = 7.5 m. The goal (40, 0, 10) is within 0.5 m from t = 19.75 s (first grid
    point 19.8 s); the wing is 0.5 m off its slot throughout."""
    s = _summary(line_log(), tmp_path, _mission())
    lead, wing = s.vehicles
    assert (lead.id, lead.system_id, wing.id, wing.system_id) == ("lead", 1, "wing", 2)
    for v in (lead, wing):
        assert v.flight_time == pytest.approx(20.0, abs=1e-6)
        assert v.path_length == pytest.approx(40.0, abs=0.02)
        assert v.max_speed == pytest.approx(2.0, abs=1e-9)
        assert v.modes == pytest.approx({"OFFBOARD": 10.0, "HOLD": 10.0}, abs=1e-6)
    assert lead.clearance == pytest.approx({"0:cylinder": 3.0}, abs=QUANTUM)
    assert wing.clearance == pytest.approx({"0:cylinder": 7.5}, abs=QUANTUM)
    assert lead.separation == pytest.approx({"wing": 4.5}, abs=QUANTUM)
    assert wing.separation == pytest.approx({"lead": 4.5}, abs=QUANTUM)
    assert lead.formation_error is None
    assert wing.formation_error == pytest.approx((0.5, 0.5, 0.5), abs=QUANTUM)
    assert s.outcome == "reached"
    assert "19.8 s" in s.detail
    assert s.window == pytest.approx((0.0, 19.8), abs=1e-6)


def test_flight_time_and_path_count_airborne_time_only(tmp_path: Path) -> None:
    """On the ground 0–2 s, climbs 6 m at 3 m/s, hovers, descends 6 m, on the ground after
    10 s: EXTENDED_SYS_STATE says airborne 2–10 s (8 s), the path is 12 m."""
    b = TlogBuilder()
    for k in range(0, 121):
        t = k / 10
        z = float(np.interp(t, [0, 2, 4, 8, 10, 12], [0, 0, 6, 6, 0, 0]))
        b.position(t, 1, (0.0, 0.0, z), (0.0, 0.0, 0.0))
        if k % 5 == 0:
            b.landed(t, 1, 2 if 2.0 <= t < 10.0 else 1)
            b.heartbeat(t, 1, HOLD, 2.0 <= t < 10.0)
    (v,) = _summary(b, tmp_path, None).vehicles
    assert v.flight_time == pytest.approx(8.0, abs=1e-6)
    assert v.path_length == pytest.approx(12.0, abs=0.01)


def _two(lead_path: Any, wing_path: Any, t_end: float, rate: float = 10.0) -> TlogBuilder:
    b = TlogBuilder()
    for k in range(round(t_end * rate) + 1):
        t = k / rate
        b.position(t, 1, lead_path(t), (0, 0, 0))
        b.position(t, 2, wing_path(t), (0, 0, 0))
    return b


def test_collided_with_another_vehicle(tmp_path: Path) -> None:
    """The wing closes on the leader sideways at 1 m/s from 4 m: separation 4 − t falls
    below 2 × vehicle_radius = 0.4 m after t = 3.6 s, first seen at the 3.7 s sample, long
    before the leader gets anywhere near the goal."""
    b = _two(lambda t: (t, 0.0, 10.0), lambda t: (t, -4.0 + min(t, 3.8), 10.0), 6.0)
    s = _summary(b, tmp_path, _mission())
    assert s.outcome == "collided"
    assert "lead and wing collided at t = 3.7 s" in s.detail
    assert s.vehicles[0].separation["wing"] == pytest.approx(0.2, abs=QUANTUM)


def test_collided_with_an_obstacle(tmp_path: Path) -> None:
    """The leader flies along y = 2.9 past the cylinder at (20, 5), r = 2: clearance
    5 − 2.9 − 2 = 0.1 m, below vehicle_radius 0.2 m from x = 20 − √(2.2² − 2.1²) = 19.344
    (t = 9.672 s), first seen at the 9.7 s sample."""
    b = _two(lambda t: (2 * t, 2.9, 10.0), lambda t: (2 * t, -1.0, 10.0), 20.0)
    s = _summary(b, tmp_path, _mission())
    assert s.outcome == "collided"
    assert s.detail.startswith("lead hit obstacle 0 at t = 9.7 s")
    assert s.vehicles[0].clearance["0:cylinder"] == pytest.approx(0.1, abs=QUANTUM)


def test_trapped_and_timeout(tmp_path: Path) -> None:
    """Hovering 20 m short of the goal longer than 400 planner steps at cruise speed
    (400 × 0.1 m / 3 m/s = 13.3 s) is trapped; a log that ends sooner is a timeout."""
    window = TRAP_STEPS * 0.1 / 3.0
    hover = _two(lambda t: (20.0, 0.0, 10.0), lambda t: (20.0, -4.0, 10.0), window + 2.0)
    s = _summary(hover, tmp_path, _mission())
    assert s.outcome == "trapped"
    assert s.detail.startswith("lead moved 0.00 m in 13.3 s, 20.00 m from its target")
    short = _two(lambda t: (20.0, 0.0, 10.0), lambda t: (20.0, -4.0, 10.0), window - 2.0)
    assert _summary(short, tmp_path, _mission()).outcome == "timeout"


def test_without_a_mission_and_with_a_vehicle_missing(tmp_path: Path) -> None:
    s = _summary(line_log(), tmp_path, None)
    assert [v.id for v in s.vehicles] == ["sys1", "sys2"]
    assert s.outcome is None and "--mission" in s.detail
    assert s.vehicles[0].clearance == {}
    assert s.vehicles[0].separation == pytest.approx({"sys2": 4.5}, abs=QUANTUM)
    three = dict(LINE_MISSION)
    three["vehicles"] = [
        *LINE_MISSION["vehicles"],
        {
            "id": "tail",
            "role": "follower",
            "start": [-4, 0, 10],
            "slot": {"offset": [-4, 0, 0]},
            "system_id": 9,
        },
    ]
    s = _summary(line_log(), tmp_path, Mission.from_dict(three))
    assert s.missing == ["tail"]
    assert s.outcome == "reached"  # judged on the vehicles the log has


# --- re-planning ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def replan_mission() -> Mission:
    return Mission.from_dict(REPLAN_MISSION)


def _replan_log(tmp: Path, mission: Mission, **kw: Any) -> TelemetryLog:
    return read_log(planned_log(mission, 140, **kw).save(tmp / "planned.tlog"), origin=ORIGIN)


def test_replan_reproduces_the_planners_own_setpoints(
    tmp_path: Path, replan_mission: Mission
) -> None:
    log = _replan_log(tmp_path, replan_mission)
    r = replan(log, replan_mission)
    assert r.ticks == 140  # the five form-up ticks are not the mission's
    assert r.window is not None
    for name in ("lead", "wing"):
        assert r.compared[name] == 140
        # float32 setpoints; at a tick or two a sample's millimetre altitude quantum moves
        # the barrier's stateful bound by ~2e-5 m/s
        assert r.max_diff[name] < 1e-4
        assert r.rms_diff[name] < 1e-5
    # The leader really did pass the obstacle: it was pushed sideways (y < 0).
    assert r.recorded["lead"][:, 1].min() < -0.1


def test_replan_with_an_override_differs(tmp_path: Path, replan_mission: Mission) -> None:
    log = _replan_log(tmp_path, replan_mission)
    stronger = replan(log, replan_mission.with_overrides({"planner.k_obs": 20}))
    assert stronger.max_diff["lead"] > 0.05
    # Twice the repulsion pushes harder away from the obstacle (north of the path): the
    # re-planned velocities point further south than the recorded ones somewhere.
    dy = stronger.replanned["lead"][:, 1] - stronger.recorded["lead"][:, 1]
    assert dy.min() < -0.02


def test_replan_uses_the_recorded_goal_distance_to_pick_the_sample_seen(
    tmp_path: Path, replan_mission: Mission
) -> None:
    """A report that arrived after the planner read its positions (1 ms before the setpoint
    was recorded) is told apart by the recorded goal distance; without those diagnostics,
    the latest sample is taken and the re-plan differs."""
    blind = _replan_log(tmp_path, replan_mission, diagnostics=False)
    assert replan(blind, replan_mission).max_diff["lead"] > 1e-3
    no_race = _replan_log(tmp_path, replan_mission, diagnostics=False, race=False)
    assert replan(no_race, replan_mission).max_diff["lead"] < 1e-5


def test_replan_refuses_logs_it_cannot_replan(tmp_path: Path, replan_mission: Mission) -> None:
    b = TlogBuilder()
    b.position(0.0, 1, (0, 0, 10), (0, 0, 0))
    b.position(0.0, 2, (-3, 0, 10), (0, 0, 0))
    log = read_log(b.save(tmp_path / "n.tlog"), origin=ORIGIN)
    with pytest.raises(TelemetryError, match="no velocity setpoints"):
        replan(log, replan_mission)
    only_one = TlogBuilder()
    only_one.position(0.0, 1, (0, 0, 10), (0, 0, 0))
    log = read_log(only_one.save(tmp_path / "o.tlog"), origin=ORIGIN)
    with pytest.raises(TelemetryError, match="missing: wing"):
        replan(log, replan_mission)


# --- CSV, stream -----------------------------------------------------------------------------
def test_csv_per_vehicle(tmp_path: Path) -> None:
    log = read_log(line_log().save(tmp_path / "line.tlog"), origin=ORIGIN)
    files = write_csv(log, _mission(), tmp_path / "csv")
    assert [f.name for f in files] == ["1-lead.csv", "2-wing.csv"]
    with files[0].open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [
        "t", "x", "y", "z", "vx", "vy", "vz", "mode", "armed",
        "sp_vx", "sp_vy", "sp_vz", "apf_x", "apf_y", "apf_z",
    ]  # fmt: skip
    assert len(rows) == 201
    row = rows[50]  # t = 5 s
    assert float(row["t"]) == pytest.approx(5.0)
    assert float(row["x"]) == pytest.approx(10.0, abs=QUANTUM)
    assert float(row["z"]) == pytest.approx(10.0, abs=QUANTUM)
    assert float(row["vx"]) == pytest.approx(2.0)
    assert (row["mode"], row["armed"]) == ("OFFBOARD", "1")
    assert rows[150]["mode"] == "HOLD"
    assert float(row["sp_vx"]) == pytest.approx(2.0)
    assert float(row["apf_x"]) == pytest.approx(30.0)
    no_mission = write_csv(log, None, tmp_path / "csv2")
    assert [f.name for f in no_mission] == ["1-sys1.csv", "2-sys2.csv"]


def _listener() -> tuple[socket.socket, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    return sock, int(sock.getsockname()[1])


def _receive(sock: socket.socket, into: list[tuple[float, bytes]]) -> threading.Thread:
    """Collect datagrams until none came for 0.5 s (the first may take up to 20 s)."""
    sock.settimeout(20.0)

    def run() -> None:
        while True:
            try:
                data = sock.recv(65536)
            except OSError:  # the timeout, or the socket closed under a failed test
                return
            into.append((time.monotonic(), data))
            sock.settimeout(0.5)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_stream_resends_every_record_with_scaled_timing(tmp_path: Path) -> None:
    """The 20 s line log at ×20 takes 1 s; every record arrives as sent, in order."""
    b = line_log()
    log = read_log(b.save(tmp_path / "line.tlog"), origin=ORIGIN)
    sock, port = _listener()
    got: list[tuple[float, bytes]] = []
    with sock:
        thread = _receive(sock, got)
        began = time.monotonic()
        sent = stream(log, f"udpout:127.0.0.1:{port}", speed=20.0)
        elapsed = time.monotonic() - began
        thread.join(5.0)
    assert sent == log.records == len(b.records)
    assert elapsed == pytest.approx(1.0, abs=0.3)
    assert [d for _, d in got] == [r[8:] for r in b.records]
    # A live parser decodes them: the 100th position of system 1 is 2 m/s × 4.95 s east.
    parser = mavlink.MAVLink(None)
    msgs = [parser.decode(bytearray(d)) for _, d in got]
    pos = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1]
    assert len(pos) == 201


def test_stream_refuses_bad_arguments(tmp_path: Path) -> None:
    log = read_log(line_log().save(tmp_path / "line.tlog"), origin=ORIGIN)
    with pytest.raises(TelemetryError, match="--speed must be > 0"):
        stream(log, "udpout:127.0.0.1:9", speed=0.0)
    with pytest.raises(TelemetryError, match="--speed must be > 0 and finite"):
        stream(log, "udpout:127.0.0.1:9", speed=float("nan"))
    with pytest.raises(TelemetryError, match=r"not a stream URL .*udpout:HOST:PORT"):
        stream(log, "bogus", speed=1.0)  # before: "No module named 'serial'"


# --- the command line ----------------------------------------------------------------------
@pytest.fixture
def wide(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "250")


def test_cli_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str], wide: None) -> None:
    log = line_log().save(tmp_path / "line.tlog")
    mission = _write_mission(tmp_path, LINE_MISSION)
    assert main(["replay", str(log), "--mission", str(mission)]) == 0
    out = capsys.readouterr().out
    assert "1271 records, 20.0 s, 2 vehicle(s); frame: mission (line)" in out
    assert "lead (1)" in out and "wing (2)" in out
    assert "0:cylinder 3.00" in out and "0:cylinder 7.50" in out
    assert "0.50 / 0.50 / 0.50" in out
    assert "OFFBOARD 10.0" in out
    assert "outcome: reached — formation at the goal at t = 19.8 s" in out
    assert main(["replay", str(log)]) == 0
    out = capsys.readouterr().out
    assert "sys1 (1)" in out and "frame: first HOME_POSITION of system 1" in out
    assert "outcome: unknown" in out


def test_cli_every_option(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    wide: None,
    replan_mission: Mission,
) -> None:
    log = planned_log(replan_mission, 60).save(tmp_path / "planned.tlog")
    mission = _write_mission(tmp_path, REPLAN_MISSION)
    png = tmp_path / "replay.png"
    sock, port = _listener()
    got: list[tuple[float, bytes]] = []
    with sock:
        thread = _receive(sock, got)
        code = main(
            [
                "replay", str(log), "--mission", str(mission), "--replan",
                "--set", "planner.k_obs=20", "--csv", str(tmp_path / "csv"),
                "--plot", str(png), "--stream", f"udpout:127.0.0.1:{port}", "--speed", "50",
            ]
        )  # fmt: skip
        thread.join(5.0)
    out = capsys.readouterr().out
    assert code == 0
    assert "re-planned vs recorded setpoints" in out
    lines = [ln for ln in out.splitlines() if "recorded mission" in ln]
    assert len(lines) == 1 and "0.00 / 0.00 (60)" in lines[0]
    assert any("planner.k_obs=20" in ln for ln in out.splitlines())
    assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == ["1-lead.csv", "2-wing.csv"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"{len(got)} packets sent" in out and len(got) > 500


def test_cli_plot_without_a_mission(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = line_log().save(tmp_path / "line.tlog")
    assert main(["replay", str(log), "--plot", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def _one_red_line(capsys: pytest.CaptureFixture[str], text: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("error: ") and text in err


def test_cli_errors_are_one_red_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], wide: None
) -> None:
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert main(["replay", str(empty)]) == 1
    _one_red_line(capsys, f"{empty}: empty file")
    text = tmp_path / "notes.txt"
    text.write_text("not a log\n" * 100)
    assert main(["replay", str(text)]) == 1
    _one_red_line(capsys, "not a MAVLink .tlog: no valid record in 1000 bytes")
    log = line_log().save(tmp_path / "line.tlog")
    # Usage errors: exit 2.
    assert main(["replay", str(log), "--set", "planner.k_obs=20"]) == EXIT_USAGE
    _one_red_line(capsys, "--set only changes what --replan computes")
    assert main(["replay", str(log), "--replan"]) == EXIT_USAGE
    _one_red_line(capsys, "--replan needs --mission")
    mission = _write_mission(tmp_path, LINE_MISSION)
    argv = ["replay", str(log), "--mission", str(mission), "--replan", "--set", "x"]
    assert main(argv) == EXIT_USAGE
    _one_red_line(capsys, "bad override 'x'")
    argv = ["replay", str(log), "--stream", "udpout:127.0.0.1:9", "--speed", "-1"]
    assert main(argv) == EXIT_USAGE
    _one_red_line(capsys, "--speed -1: must be > 0")


def test_cli_damaged_log_gives_a_partial_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], wide: None
) -> None:
    b = line_log()
    data = b.bytes()
    cut = len(data) // 2 + 5
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(data[:cut] + b"\x00garbage\xfd\xfe" * 30 + data[cut:-3])
    mission = _write_mission(tmp_path, LINE_MISSION)
    assert main(["replay", str(damaged), "--mission", str(mission)]) == 0
    out = capsys.readouterr().out
    assert "skipped 3 corrupt or truncated record(s)" in out
    assert "the summary covers the rest" in out
    assert "outcome: reached" in out


def test_replay_of_the_mock_s_own_log_after_a_short_hover(tmp_path: Path) -> None:
    """The arm → hover log of test_telemetry, summarised: a log of the mock's modes."""
    b = TlogBuilder()
    b.home(0.0, 1, (0, 0, 0))
    for k in range(31):
        t = k / 10
        b.position(t, 1, (0.0, 0.0, min(t, 2.0) * 2.5), (0.0, 0.0, 2.5 if t < 2 else 0.0))
        if k % 10 == 0:
            b.heartbeat(t, 1, OFFBOARD if t < 2 else HOLD, True)
    (v,) = _summary(b, tmp_path, None).vehicles
    assert v.path_length == pytest.approx(5.0, abs=0.01)
    assert v.max_speed == pytest.approx(2.5)
    assert v.modes == pytest.approx({"OFFBOARD": 2.0, "HOLD": 1.0})
