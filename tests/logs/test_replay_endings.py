"""``apf-mav replay``'s outcome of a flight that says how it ended, in the flight's own
words (the controller's STATUSTEXTs, apf_mav/flight/sequence.py), and the log's vehicles
against the mission's."""

from __future__ import annotations

from pathlib import Path

import pytest

from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import ReplaySummary, summarise
from apf_mav.mission import Mission
from apf_mav.sim.simulate import TRAP_STEPS
from tests.logs.fleet_synth import FLEET_MISSION, fleet_log, fleet_mission, say
from tests.logs.synth import CONTROLLER, ORIGIN, TlogBuilder, line_log

#: How long holding still takes to count as trapped: 400 steps of 0.1 m at 3 m/s.
TRAP_WINDOW = TRAP_STEPS * 0.1 / 3.0
SEPARATION_ABORT = (
    "abort: separation 0.80 m between f1 and f2 below flight.min_separation 1 m: all hold"
)


def _summary(b: TlogBuilder, tmp: Path, mission: Mission | None = None) -> ReplaySummary:
    log = read_log(b.save(tmp / "fleet.tlog"), origin=ORIGIN)
    return summarise(log, fleet_mission() if mission is None else mission)


# --- the flight's own ending -----------------------------------------------------------------
def test_an_interrupted_flight_is_interrupted_not_trapped(tmp_path: Path) -> None:
    """Ctrl-C at t = 8 s: the flight writes "signal: SIGINT received", then "abort:
    interrupted by SIGINT", and the vehicles hold for 16 s (longer than the trap window).
    Judged on the whole log the hold looks like a trap (what replay said before); the
    flight was interrupted."""
    b = fleet_log(
        stop_at=8.0,
        hold_for=16.0,
        events=[
            (8.0, "signal: SIGINT received"),
            (8.05, "abort: interrupted by SIGINT"),
            (8.6, "holding: vehicles left hovering in HOLD"),
        ],
    )
    s = _summary(b, tmp_path)
    assert s.outcome == "interrupted", s.detail
    assert s.detail.startswith("SIGINT received at t = 8.0 s")
    assert "leader 24.00 m from the goal" in s.detail
    assert "trapped" not in s.detail and "moved" not in s.detail
    assert s.window == pytest.approx((0.0, 8.0), abs=1e-6)
    assert s.ending is not None and s.ending.kind == "interrupted"  # the event itself


def test_a_separation_abort_is_aborted_with_its_reason(tmp_path: Path) -> None:
    """The separation failsafe at t = 8 s, then 5 s of hold (shorter than the trap window):
    before, a "timeout"; it is "aborted", with the controller's reason."""
    b = fleet_log(stop_at=8.0, hold_for=5.0, events=[(8.0, SEPARATION_ABORT)])
    s = _summary(b, tmp_path)
    assert s.outcome == "aborted", s.detail
    assert s.detail.startswith(
        "separation 0.80 m between f1 and f2 below flight.min_separation 1 m: all hold "
        "(at t = 8.0 s)"
    )
    assert s.reported == SEPARATION_ABORT  # the chunked STATUSTEXT, whole


def test_a_flight_error_is_aborted(tmp_path: Path) -> None:
    b = fleet_log(stop_at=8.0, hold_for=3.0, events=[(8.0, "error: vehicle f1: link lost")])
    s = _summary(b, tmp_path)
    assert s.outcome == "aborted"
    assert s.detail.startswith("error: vehicle f1: link lost (at t = 8.0 s)")


def test_a_trap_before_the_abort_is_told_but_the_abort_is_the_outcome(tmp_path: Path) -> None:
    """Stopped at 8 s, the mission times out at 23 s: the trap window (13.3 s) closed
    before the abort, so the detail says so; holding after the abort is never a trap."""
    b = fleet_log(
        stop_at=8.0, hold_for=16.0, events=[(23.0, "abort: mission not complete within 23 s")]
    )
    s = _summary(b, tmp_path)
    assert s.outcome == "aborted"
    assert s.detail.startswith("mission not complete within 23 s (at t = 23.0 s)")
    assert f"before it, leader moved 0.00 m in {TRAP_WINDOW:.1f} s" in s.detail
    # The same log stopped 1 s after the abort: no trap yet before it.
    short = fleet_log(
        stop_at=8.0, hold_for=16.0, events=[(20.0, "abort: mission not complete within 20 s")]
    )
    s = _summary(short, tmp_path)
    assert s.outcome == "aborted" and "before it" not in s.detail


def test_without_an_ending_event_the_measured_rules_apply(tmp_path: Path) -> None:
    """No ending event (a controller that died, another GCS's log): hovering counts as
    trapped, as before."""
    s = _summary(fleet_log(stop_at=8.0, hold_for=16.0), tmp_path)
    assert s.outcome == "trapped"
    assert s.detail.startswith(f"leader moved 0.00 m in {TRAP_WINDOW:.1f} s")
    assert s.ending is None


def test_an_arrival_is_reached_and_the_return_is_not_measured(tmp_path: Path) -> None:
    """Take-off (3 s, followers on the ground), the mission (20 s), 1 s of hold, the
    arrival event, the return (3 s, followers fly off their slots): reached, and the
    formation error is the mission phase's only."""
    b = fleet_log(
        hold_for=1.0,
        climb=3.0,
        land=3.0,
        events=[(20.5, "arrived: leader 0.00 m from the goal, worst follower 0.00 m")],
    )
    s = _summary(b, tmp_path)
    assert s.outcome == "reached"
    assert s.detail.startswith("formation at the goal at t = 22.")
    assert s.window == pytest.approx((3.0, 23.5), abs=1e-6)
    for v in s.vehicles[1:]:
        assert v.formation_error is not None and v.formation_error[2] < 0.05


def test_an_arrival_the_log_does_not_show_says_so(tmp_path: Path) -> None:
    """The flight says it arrived, but measured against a mission whose goal is elsewhere
    the formation never got there: reached (the flight's word), and the disagreement."""
    b = fleet_log(
        hold_for=1.0, events=[(20.5, "arrived: leader 0.10 m from the goal, worst follower 0 m")]
    )
    s = _summary(b, tmp_path, fleet_mission(goal=[40.0, 30.0, 10.0]))
    assert s.outcome == "reached"
    assert "the log never shows the formation within the mission's tolerances" in s.detail
    assert "leader 30.00 m from the goal" in s.detail


def test_a_collision_after_the_ending_is_still_a_collision(tmp_path: Path) -> None:
    """The leader and its wing arrive, then the wing closes on the leader during the
    return: collided, whatever the flight reported."""
    b = TlogBuilder()
    for k in range(201):
        t = k / 10
        b.position(t, 1, (min(t, 10.0) * 4.0, 0.0, 10.0), (0.0, 0.0, 0.0))
        wing_y = -4.0 + max(0.0, t - 12.0)  # from t = 12 s, 1 m/s towards the leader
        b.position(t, 2, (min(t, 10.0) * 4.0, min(wing_y, 0.0), 10.0), (0.0, 0.0, 0.0))
    say(b, 0.0, "mission: to the goal")
    say(b, 10.5, "arrived: leader 0.00 m from the goal, worst follower 0.00 m", ident=2)
    mission = Mission.from_dict(
        {
            **FLEET_MISSION,
            "vehicles": [
                FLEET_MISSION["vehicles"][0],
                {
                    "id": "wing",
                    "role": "follower",
                    "start": [0, -4, 10],
                    "slot": {"offset": [0, -4, 0]},
                    "system_id": 2,
                },
            ],
            "obstacles": [],
        }
    )
    s = summarise(read_log(b.save(tmp_path / "c.tlog"), origin=ORIGIN), mission)
    assert s.outcome == "collided"
    assert s.detail.startswith("leader and wing collided at t = 15.")
    assert s.ending is not None and s.ending.kind == "arrived"


def test_flight_ending_reads_the_controllers_first_ending_only(tmp_path: Path) -> None:
    """Under the controller's system id, after the mission began: "abort during abort" and
    later lines do not replace the first ending; a vehicle's own STATUSTEXT is not the
    controller's."""
    from apf_mav.logs.events import flight_ending

    b = line_log()
    say(b, 1.0, "mission: to the goal")
    b.statustext(2.0, "abort: not the controller", system=1)  # the autopilot's own
    say(b, 3.0, "planner: wing trap escape Type 1", ident=2)
    say(b, 4.0, "signal: SIGTERM received", ident=3)
    say(b, 4.1, "abort: interrupted by SIGTERM", ident=4)
    say(b, 5.0, "abort during abort: wing: link lost; landing everyone", ident=5)
    log = read_log(b.save(tmp_path / "e.tlog"), origin=ORIGIN)
    ending = flight_ending(log, CONTROLLER)
    assert ending is not None
    assert ending.t == pytest.approx(4.0)
    assert (ending.kind, ending.reason) == ("interrupted", "SIGTERM")
    assert flight_ending(log, 99) is None  # nothing under another system id


# --- the mission against the log -----------------------------------------------------------
def test_a_log_with_vehicles_the_mission_does_not_name_is_refused(tmp_path: Path) -> None:
    """The six-vehicle log replayed with a one-vehicle mission: before, system 1 was
    renamed after the mission's vehicle and the rest measured silently."""
    from apf_mav.logs.replay import match_mission

    log = read_log(fleet_log().save(tmp_path / "fleet.tlog"), origin=ORIGIN)
    one = Mission.from_dict({**FLEET_MISSION, "vehicles": FLEET_MISSION["vehicles"][:1]})
    match = match_mission(log, one)
    assert match.fatal and not match.agrees
    assert match.extra == (2, 3, 4, 5, 6)
    text = match.describe()
    assert "the log has 6 vehicle(s) (system id(s) 1, 2, 3, 4, 5, 6)" in text
    assert "the mission names 1 (leader = 1)" in text
    assert "in the log, not in the mission: system id(s) 2, 3, 4, 5, 6" in text
    assert "\n" not in text
    assert summarise(log, one).match == match


def test_a_mission_vehicle_missing_from_the_log_is_named(tmp_path: Path) -> None:
    from apf_mav.logs.replay import match_mission

    log = read_log(fleet_log().save(tmp_path / "fleet.tlog"), origin=ORIGIN)
    seven = {
        **FLEET_MISSION,
        "vehicles": [
            *FLEET_MISSION["vehicles"],
            {
                "id": "f6",
                "role": "follower",
                "start": [-9, 0, 10],
                "slot": {"offset": [-9, 0, 0]},
                "system_id": 9,
            },
        ],
    }
    match = match_mission(log, Mission.from_dict(seven))
    assert match.fatal
    assert match.missing == (("f6", 9),)
    assert "in the mission, not in the log: f6 (system id 9)" in match.describe()
    assert match_mission(log, fleet_mission()).agrees


def test_a_ulog_of_one_vehicle_of_the_mission_is_a_warning() -> None:
    """A PX4 ULog holds one vehicle: one of the mission's is still worth measuring."""
    from apf_mav.logs.replay import MissionMatch

    match = MissionMatch(
        log_ids=(3,),
        mission_ids=(("leader", 1), ("f1", 3)),
        missing=(("leader", 1),),
        extra=(),
        one_vehicle_format=True,
    )
    assert not match.fatal and not match.agrees
    assert "a ULog holds one vehicle" in match.describe()
    none_of_them = MissionMatch((7,), (("leader", 1),), (("leader", 1),), (7,), True)
    assert none_of_them.fatal
