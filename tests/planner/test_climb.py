"""``climb_over``: flying over is an escape too, where it is shorter and the ceiling allows."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from apf_mav.core import geometry
from apf_mav.core.geometry import Obstacles
from apf_mav.mission import Mission
from apf_mav.planner import Event, Planner
from apf_mav.planner.step import CEILING_MARGIN, ceiling_of
from apf_mav.sim.simulate import simulate
from tests.support.paths import MISSIONS


def wall() -> Mission:
    return Mission.from_yaml(MISSIONS / "climb_over.yaml")


def starts(events: Sequence[Event], kind: str) -> list[str]:
    return [e.detail for e in events if e.kind == "escape_start" and kind in e.detail]


def test_a_formation_climbs_over_a_low_wall_instead_of_going_round() -> None:
    mission = wall()
    climbed = simulate(mission)
    assert climbed.outcome == "reached", climbed.detail
    assert starts(climbed.events, "climb"), climbed.events
    top = max(o.height for o in mission.obstacles)
    assert climbed.positions[:, 0, 2].max() > top  # the leader went over
    assert climbed.min_obstacle_clearance >= mission.planner.vehicle_radius
    round_ = simulate(mission.with_overrides({"planner.climb_over": False}))
    assert round_.outcome == "reached" and not starts(round_.events, "climb")
    assert round_.positions[:, 0, 2].max() < top  # round the end, below the tops
    assert climbed.path_lengths[0] < 0.75 * round_.path_lengths[0]


def test_no_climb_above_the_ceiling() -> None:
    """With the geofence top 1 m over the wall, a climb would end above the ceiling: round."""
    low = wall().with_overrides({"flight.geofence.max": [100.0, 50.0, 13.0]})
    assert ceiling_of(low) == 13.0 - CEILING_MARGIN
    r = simulate(low)
    assert not starts(r.events, "climb") and starts(r.events, "tangent"), r.events
    assert r.positions[..., 2].max() <= 13.0


def test_the_ceiling_is_each_missions_geofence_top_in_a_batch_too() -> None:
    other = Mission.from_yaml(MISSIONS / "paper_type1.yaml")  # the default geofence, 80 m
    assert other.flight.geofence is not None
    assert ceiling_of(other) == other.flight.geofence.max[2] - CEILING_MARGIN
    batch = Planner.batch([wall(), other])
    np.testing.assert_array_equal(
        batch.ceiling, [ceiling_of(wall())] * len(wall().vehicles) + [ceiling_of(other)]
    )
    assert ceiling_of(wall()) != ceiling_of(other)


def test_walls_join_obstacles_no_drone_passes_between() -> None:
    obs = Obstacles.from_arrays(
        [(0.0, 0.0), (2.5, 0.0), (5.0, 0.0), (20.0, 0.0), (21.0, 3.0)],
        [1.0, 1.0, 1.0, 1.0, 1.0],
        [10.0] * 5,
        [False] * 5,
    )
    labels = geometry.walls(obs, gap=1.0)  # 0-1 and 1-2 0.5 m apart; 3-4 1.16 m apart
    assert labels[0] == labels[1] == labels[2]
    assert len({labels[0], labels[3], labels[4]}) == 3
    grouped = geometry.walls(obs, gap=1.0, groups=np.array([0, 1, 1, 0, 0]))
    assert grouped[0] != grouped[1] and grouped[1] == grouped[2]
