"""One process per vehicle, end to end: ``apf-mav fly MISSION --vehicle ID`` per vehicle,
each over real MAVSDK to its own mock autopilot only, the companions talking through the
mock radio (``sitl_mock.radio``) with latency, loss and partitions. What happened is read
from the mock's own .tlog (what its vehicles flew) and its referee, not from the
controllers' word; the companions' logs give only the moments (arrival, the mission's
start)."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from apf_mav.logs.reader import read_logs
from apf_mav.logs.replay import summarise
from tests.flight.conftest import SHORT
from tests.flight.helpers import TlogFlight
from tests.onboard.harness import OnboardFleet
from tests.support.paths import ROOT
from tests.support.tlog import tlog_messages

FORMATION = ROOT / "missions" / "formation.yaml"
CONTROLLER = 245


def _short(tmp: Path, **flight: object) -> Path:
    """The flight tests' short mission (a leader, two followers), longer: 30 m to the goal,
    so that faults can strike mid-mission."""
    doc = yaml.safe_load(yaml.safe_dump(SHORT))
    doc["goal"] = [30.0, 12.0, 5.0]
    doc["flight"].update(flight)
    path = tmp / "short.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _events(tlog: Path) -> list[tuple[float, str]]:
    """A companion's own event lines (its STATUSTEXTs, chunks joined), with unix times."""
    out: list[tuple[float, str]] = []
    for usec, msg in tlog_messages(tlog):
        if msg.get_type() != "STATUSTEXT" or msg.get_srcSystem() != CONTROLLER:
            continue
        t, text = usec * 1e-6, str(msg.text)
        if out and len(out[-1][1]) % 50 == 0 and t - out[-1][0] < 1e-3:
            out[-1] = (out[-1][0], out[-1][1] + text)
        else:
            out.append((t, text))
    return out


def _event_time(fleet: OnboardFleet, vehicle: str, prefix: str) -> float:
    return _first(fleet, vehicle, prefix)[0]


def _first(fleet: OnboardFleet, vehicle: str, prefix: str) -> tuple[float, str]:
    for t, text in _events(fleet.companion(vehicle).tlog()):
        if text.startswith(prefix):
            return t, text
    raise AssertionError(f"{vehicle}: no event {prefix!r}\n{fleet.outputs()}")


def _wait_event(fleet: OnboardFleet, vehicle: str, prefix: str, within: float) -> float:
    end = time.monotonic() + within
    while time.monotonic() < end:
        logs = list(fleet.companion(vehicle).logs.glob("*.tlog"))
        if logs:
            for t, text in _events(logs[0]):
                if text.startswith(prefix):
                    return t
        time.sleep(0.5)
    raise AssertionError(f"{vehicle}: no {prefix!r} within {within:g} s\n{fleet.outputs()}")


def _check_arrival(fleet: OnboardFleet, truth: TlogFlight) -> None:
    """The centralised flight's acceptance, on what the mock's vehicles flew: at the
    leader's arrival the leader is within goal_tolerance and every follower within
    slot_tolerance of its slot; separations held through the mission."""
    m = fleet.mission
    sids = [v.system_id for v in m.vehicles]
    t_arr = _event_time(fleet, m.vehicles[m.leader_index].id, "arrived")
    t_mission = _event_time(fleet, m.vehicles[m.leader_index].id, "mission")
    pos = np.array([truth.position_at(s, t_arr) for s in sids])
    leader = m.leader_index
    assert np.linalg.norm(pos[leader] - m.goal_array) <= m.flight.goal_tolerance
    err = np.linalg.norm(pos - (pos[leader] + m.slot_offsets), axis=1)
    for i, v in enumerate(m.vehicles):
        if not v.is_leader:
            assert err[i] <= m.flight.slot_tolerance, (v.id, err[i])
    for t in np.linspace(t_mission, t_arr, 200):
        p = np.array([truth.position_at(s, t) for s in sids])
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(sids)) * 1e9
        assert d.min() >= m.flight.min_separation, t


def _replay_merged(fleet: OnboardFleet) -> None:
    """``apf-mav replay`` of the companions' logs together: every vehicle, and the
    centralised fleet summary's outcome."""
    logs = [c.tlog() for c in fleet.companions]
    summary = summarise(read_logs(logs), fleet.mission)
    assert sorted(v.id for v in summary.vehicles) == sorted(fleet.mission.ids)
    assert summary.outcome == "reached", summary.detail
    assert summary.reported is not None and summary.reported.startswith("arrived")


def _all_down_unharmed(fleet: OnboardFleet) -> None:
    summary = fleet.summary
    assert summary is not None, fleet.outputs()
    assert summary["collisions"] == 0, [v["contacts"] for v in summary["vehicles"]]
    assert summary["errors"] == []
    for v in summary["vehicles"]:
        assert not v["armed"] and v["landed_state"] == "ON_GROUND", v


@pytest.fixture
def fleets() -> Iterator[list[OnboardFleet]]:
    started: list[OnboardFleet] = []
    yield started
    for f in started:
        f.stop()


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_shipped_formation_flown_by_six_processes(
    tmp_path: Path, fleets: list[OnboardFleet]
) -> None:
    fleet = OnboardFleet.start(FORMATION, tmp_path, fast=False)
    fleets.append(fleet)
    codes = fleet.wait(800)
    fleet.stop()
    assert set(codes.values()) == {0}, fleet.outputs()
    _all_down_unharmed(fleet)
    truth = fleet.read_truth()
    _check_arrival(fleet, truth)
    _replay_merged(fleet)
    # on_arrival return: each vehicle back on the ground at its own home
    for v in fleet.mission.vehicles:
        last = truth.positions[v.system_id][-1]
        assert np.hypot(*(last[:2] - np.array(v.home_xy))) < 1.0, (v.id, last)


@pytest.mark.slow  # ~35 s each: with the six-process flight, in CI's slow stage
@pytest.mark.timeout(400)
@pytest.mark.parametrize(
    ("latency", "jitter", "loss"),
    [(0.0, 0.0, 0.2), (0.2, 0.0, 0.0), (0.1, 0.1, 0.0)],
    ids=["loss20", "lat200ms", "reordered"],
)
def test_the_formation_arrives_over_a_poor_radio(
    tmp_path: Path, fleets: list[OnboardFleet], latency: float, jitter: float, loss: float
) -> None:
    """20 % of the copies lost; 200 ms late; 0–200 ms late (overtaking each other)."""
    fleet = OnboardFleet.start(
        _short(tmp_path), tmp_path, latency=latency, jitter=jitter, loss=loss
    )
    fleets.append(fleet)
    codes = fleet.wait(300)
    fleet.stop()
    assert set(codes.values()) == {0}, fleet.outputs()
    _all_down_unharmed(fleet)
    _check_arrival(fleet, fleet.read_truth())
    _replay_merged(fleet)
    stats = fleet.radio.stats
    assert stats is not None
    if loss:  # the radio did lose that share (the test is of a lossy radio)
        lost, got = sum(stats["lost"]), sum(stats["delivered"])
        assert 0.15 < lost / (lost + got) < 0.25


@pytest.mark.timeout(400)
def test_a_companion_killed_mid_mission(tmp_path: Path, fleets: list[OnboardFleet]) -> None:
    """SIGKILL f1's companion: its autopilot's own failsafe lands it (the mock's truth); the
    others see it lost within link_timeout_s and follow on_abort (land)."""
    fleet = OnboardFleet.start(_short(tmp_path), tmp_path)
    fleets.append(fleet)
    _wait_event(fleet, "leader", "mission", 200)
    time.sleep(3.0)
    killed = time.time()
    fleet.companion("f1").proc.send_signal(signal.SIGKILL)
    codes = fleet.wait(300)
    fleet.stop()
    assert codes["f1"] == -signal.SIGKILL
    assert codes["leader"] == 1 and codes["f2"] == 1, fleet.outputs()  # aborted
    _all_down_unharmed(fleet)
    timeout = fleet.mission.flight.link_timeout_s
    for who in ("leader", "f2"):
        # f1 lost, seen by itself or in the leader's abort heard in the same tick
        t, reason = _first(fleet, who, "abort")
        assert "f1: link lost" in reason, reason
        assert killed + timeout - 0.2 < t < killed + timeout + 1.0, (who, t - killed)
    truth = fleet.read_truth()
    # f1 came down where it was (no one flew it home), after its setpoints stopped
    f1 = fleet.mission.vehicles[1].system_id
    t_kill = np.searchsorted(truth.times[f1], killed)
    at_kill = truth.positions[f1][t_kill]
    last = truth.positions[f1][-1]
    assert last[2] < 0.3 and np.hypot(*(last[:2] - at_kill[:2])) < 5.0, (at_kill, last)
    modes = [c for t, _, c in truth.heartbeats[f1] if t > killed]
    assert any((c >> 16) & 0xFF == 4 and (c >> 24) & 0xFF == 6 for c in modes)  # AUTO.LAND


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_partition_splitting_the_followers_from_the_leader(
    tmp_path: Path, fleets: list[OnboardFleet]
) -> None:
    """The followers lose the leader: they hold, then land (on_abort); the leader, hearing
    no follower, does the same. Everyone lands where it is, unharmed."""
    fleet = OnboardFleet.start(_short(tmp_path), tmp_path)
    fleets.append(fleet)
    _wait_event(fleet, "leader", "mission", 200)
    time.sleep(3.0)
    fleet.radio.partition([[0], [1, 2]])
    codes = fleet.wait(300)
    fleet.stop()
    assert set(codes.values()) == {1}, fleet.outputs()
    _all_down_unharmed(fleet)
    for f in ("f1", "f2"):
        _, reason = _first(fleet, f, "abort")
        # seen itself, or in the other follower's abort heard first
        assert "leader: link lost" in reason, reason
    # both are lost at once; the tick that sees the first one aborts
    _, reason = _first(fleet, "leader", "abort")
    assert "f1: link lost" in reason or "f2: link lost" in reason, reason


@pytest.mark.timeout(400)
def test_an_abort_reaches_every_peer_within_the_latency_and_three_periods(
    tmp_path: Path, fleets: list[OnboardFleet]
) -> None:
    """Ctrl-C on f1's companion (200 ms radio): it aborts and says so; the leader and f2
    abort on its word within the radio's latency plus three publish periods."""
    latency = 0.2
    fleet = OnboardFleet.start(_short(tmp_path), tmp_path, latency=latency)
    fleets.append(fleet)
    _wait_event(fleet, "leader", "mission", 200)
    time.sleep(3.0)
    fleet.companion("f1").proc.send_signal(signal.SIGINT)
    codes = fleet.wait(300)
    fleet.stop()
    assert codes["f1"] == 130, fleet.outputs()
    assert codes["leader"] == 1 and codes["f2"] == 1, fleet.outputs()
    _all_down_unharmed(fleet)
    t0, _ = _first(fleet, "f1", "abort: interrupted by SIGINT")
    period = 1.0 / max(fleet.mission.flight.rate_hz, 10.0)
    for who in ("leader", "f2"):
        t, reason = _first(fleet, who, "abort")
        assert "f1: left FLYING (now ABORTING): interrupted by SIGINT" in reason, reason
        assert 0.0 < t - t0 <= latency + 3 * period, (who, t - t0)
