"""Leader–follower slots: the paper's l-α-β formulas, their inverse, and Table 3."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_mav.core import formation
from apf_mav.mission import Mission
from apf_mav.planner import Planner
from tests.support import scalar_reference as ref
from tests.support.paths import ROOT

SEED = 1234
REPO = ROOT

#: Table 3: the leader's start and goal, the five followers' starts.
LEADER_START = (0.0, 0.0, 0.0)
GOAL = (72.0, 73.0, 40.0)
FOLLOWER_STARTS = [
    (-3.0, 0.0, 1.5),
    (-3.0, 0.0, -1.5),
    (-6.0, 0.0, 3.0),
    (-6.0, 0.0, 0.0),
    (-6.0, 0.0, -3.0),
]


def test_slot_offset_is_the_papers_formula() -> None:
    rng = np.random.default_rng(SEED)
    for _ in range(200):
        l_i = float(rng.uniform(0.1, 20.0))
        a = float(rng.uniform(-math.pi, math.pi))
        b = float(rng.uniform(-math.pi / 2, math.pi / 2))
        got = formation.slot_offset(l_i, a, b)
        assert got.shape == (3,)
        np.testing.assert_allclose(got, ref.slot(l_i, a, b), rtol=1e-14, atol=1e-14)
        assert float(np.linalg.norm(got)) == pytest.approx(l_i, rel=1e-14)


def test_slot_offset_directions() -> None:
    """α = β = 0 is straight behind along −x; α = 90° behind along −y; β = 90° below."""
    np.testing.assert_allclose(formation.slot_offset(3.0, 0.0, 0.0), [-3.0, 0.0, 0.0])
    np.testing.assert_allclose(
        formation.slot_offset(3.0, math.pi / 2, 0.0), [0.0, -3.0, 0.0], atol=1e-15
    )
    np.testing.assert_allclose(
        formation.slot_offset(3.0, 0.0, math.pi / 2), [0.0, 0.0, -3.0], atol=1e-15
    )


@settings(max_examples=200, deadline=None)
@given(
    l_i=st.floats(1e-3, 100.0),
    a=st.floats(-math.pi + 1e-6, math.pi),
    b=st.floats(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6),
)
def test_slot_polar_inverts_slot_offset(l_i: float, a: float, b: float) -> None:
    d, az, el = formation.slot_polar(formation.slot_offset(l_i, a, b))
    assert d == pytest.approx(l_i, rel=1e-12)
    assert el == pytest.approx(b, abs=1e-9)
    # α is only defined up to 2π (and not at all straight above/below).
    assert math.cos(az - a) == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-50.0, 50.0)] * 3))
def test_slot_offset_of_slot_polar_is_the_offset(v: tuple[float, float, float]) -> None:
    offset = np.array(v)
    back = formation.slot_offset(*formation.slot_polar(offset))
    tol = 1e-12 * float(np.linalg.norm(offset)) + 1e-15
    np.testing.assert_allclose(back, offset, rtol=0, atol=tol)


def test_slot_polar_keeps_the_horizontal_part_of_a_near_vertical_offset() -> None:
    """Regression: β = arcsin(v_z/l) lost up to ~sqrt(eps)·l here (now atan2)."""
    offset = np.array([0.0, 1e-9, 1.0])  # 1 nm sideways, 1 m up
    back = formation.slot_offset(*formation.slot_polar(offset))
    np.testing.assert_allclose(back, offset, rtol=1e-6, atol=1e-15)


def test_slot_polar_of_zero_is_zero() -> None:
    assert formation.slot_polar(np.zeros(3)) == (0.0, 0.0, 0.0)


def test_targets_and_final_positions() -> None:
    rng = np.random.default_rng(SEED)
    positions = rng.uniform(-10, 10, (5, 3))
    offsets = rng.uniform(-5, 5, (5, 3))
    goal = np.array([30.0, 20.0, 10.0])
    for leader in (0, 3):
        t = formation.targets(positions, goal, offsets, leader)
        np.testing.assert_array_equal(t[leader], goal)
        for i in range(5):
            if i != leader:
                np.testing.assert_allclose(t[i], positions[leader] + offsets[i], rtol=1e-15)
        final = formation.final_positions(goal, offsets, leader)
        np.testing.assert_array_equal(final[leader], goal)
        np.testing.assert_allclose(np.delete(final, leader, 0),
                                   np.delete(goal + offsets, leader, 0))  # fmt: skip
    np.testing.assert_array_equal(positions, positions.copy())


# ----------------------------------------------------------------------------------------
# Table 3


def _polar_degrees(offset: tuple[float, float, float]) -> dict[str, float]:
    """l, α, β of an offset from the paper's formulas, solved by hand (not slot_polar)."""
    dx, dy, dz = offset
    l_i = math.sqrt(dx * dx + dy * dy + dz * dz)
    beta = math.asin(-dz / l_i)  # Z_g − Z_0 = −l sin β
    alpha = math.atan2(-dy, -dx)  # (X_g − X_0, Y_g − Y_0) = −l cos β (cos α, sin α)
    return {
        "distance": l_i,
        "azimuth_deg": math.degrees(alpha),
        "elevation_deg": math.degrees(beta),
    }


def _table3(slot_form: str) -> dict[str, Any]:
    vehicles: list[dict[str, Any]] = [
        {"id": "leader", "role": "leader", "start": list(LEADER_START), "system_id": 1}
    ]
    for k, start in enumerate(FOLLOWER_STARTS, start=1):
        offset = (
            start[0] - LEADER_START[0],
            start[1] - LEADER_START[1],
            start[2] - LEADER_START[2],
        )
        slot: dict[str, Any] = (
            _polar_degrees(offset) if slot_form == "polar" else {"offset": list(offset)}
        )
        vehicles.append(
            {"id": f"f{k}", "role": "follower", "start": list(start), "slot": slot,
             "system_id": k + 1}
        )  # fmt: skip
    return {"version": 1, "name": "table3", "ground": None, "goal": list(GOAL),
            "vehicles": vehicles}  # fmt: skip


@pytest.mark.parametrize("slot_form", ["polar", "offset"])
def test_table3_followers_start_exactly_on_their_slots(slot_form: str) -> None:
    mission = Mission.from_dict(_table3(slot_form))
    starts = mission.starts
    np.testing.assert_array_equal(starts[0], LEADER_START)
    t = formation.targets(starts, mission.goal_array, mission.slot_offsets, mission.leader_index)
    np.testing.assert_allclose(t[1:], starts[1:], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(t[0], GOAL)
    # The planner sees the same targets at t = 0.
    planner = Planner.from_mission(mission)
    np.testing.assert_allclose(planner.targets_for(starts)[1:], starts[1:], rtol=0, atol=1e-9)


def test_table3_polar_slots_are_what_the_paper_formula_gives() -> None:
    """Independently of the mission parser: slot_offset(l, α, β) puts each follower home."""
    for start in FOLLOWER_STARTS:
        p = _polar_degrees(start)
        got = formation.slot_offset(
            p["distance"], math.radians(p["azimuth_deg"]), math.radians(p["elevation_deg"])
        )
        np.testing.assert_allclose(np.add(LEADER_START, got), start, rtol=0, atol=1e-12)
    # docs/design.md §3's worked example: f1 is l = 3.354, α = 0, β = −26.565°.
    p = _polar_degrees(FOLLOWER_STARTS[0])
    assert p["distance"] == pytest.approx(3.354, abs=5e-4)
    assert p["azimuth_deg"] == pytest.approx(0.0, abs=1e-12)
    assert p["elevation_deg"] == pytest.approx(-26.565, abs=5e-4)


def test_shipped_paper_formation_starts_on_its_slots() -> None:
    path = REPO / "missions" / "paper_formation.yaml"
    if not path.exists():
        pytest.skip("missions/paper_formation.yaml not shipped")
    mission = Mission.from_yaml(path)
    starts = mission.starts
    t = formation.targets(starts, mission.goal_array, mission.slot_offsets, mission.leader_index)
    followers = [i for i in range(len(starts)) if i != mission.leader_index]
    np.testing.assert_allclose(t[followers], starts[followers], rtol=0, atol=1e-9)
