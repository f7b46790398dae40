"""What the flight keeps of an autopilot's words: STATUSTEXT chunks joined, texts
stripped, the specific reason preferred over the generic line after it."""

from __future__ import annotations

from apf_mav.flight.link import VehicleState


def test_chunks_of_one_id_are_joined_and_the_tab_stripped() -> None:
    s = VehicleState(1)
    first = "Arming denied: Resolve system health failures firs"
    assert len(first) == 50
    s.hear_text(first, 7)
    assert s.texts_heard == 0, "a full chunk may continue"
    s.hear_text("t\t", 7)
    assert list(s.statustexts) == ["Arming denied: Resolve system health failures first"]
    assert s.texts_heard == 1


def test_a_full_last_chunk_closes_with_an_empty_one() -> None:
    s = VehicleState(1)
    s.hear_text("x" * 50, 3)
    s.hear_text("", 3)
    assert list(s.statustexts) == ["x" * 50]


def test_a_chunked_text_cut_short_is_kept_when_the_next_text_starts() -> None:
    s = VehicleState(1)
    s.hear_text("y" * 50, 4)
    s.hear_text("Takeoff detected\t", 0)
    assert list(s.statustexts) == ["y" * 50, "Takeoff detected"]
    assert s.texts_heard == 2


def test_the_specific_reason_wins_over_the_generic_line() -> None:
    s = VehicleState(1)
    s.hear_text("Ready for takeoff!")
    before = s.texts_heard
    s.hear_text("Preflight Fail: No offboard signal")
    s.hear_text("Arming denied: Resolve system health failures first\t")
    assert s.reason_since(before) == "Preflight Fail: No offboard signal"
    assert s.said_since(before) == "Arming denied: Resolve system health failures first"
    assert s.reason_since(s.texts_heard) is None


def test_every_failed_check_once_in_the_order_last_said() -> None:
    s = VehicleState(1)
    s.hear_text("Preflight Fail: Vehicle is in safety configuration")
    s.hear_text("Preflight Fail: Battery unhealthy")
    s.hear_text("Preflight Fail: Vehicle is in safety configuration")
    s.hear_text("Arming denied: Resolve system health failures first\t")
    assert s.reasons_since(0) == [
        "Preflight Fail: Battery unhealthy",
        "Preflight Fail: Vehicle is in safety configuration",
    ]
    assert s.reasons_since(3) == ["Arming denied: Resolve system health failures first"]
    assert s.reasons_since(s.texts_heard) == []
