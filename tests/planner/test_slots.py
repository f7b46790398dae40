"""``narrow_slots``, ``narrow_together`` and ``follower_catch_up``: a formation that narrows
past obstacles, as one, and followers that catch up in the open and past an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.core.geometry import Obstacles, PairIndex, min_clearance, paper_distance
from apf_mav.planner import FleetState, Planner
from apf_mav.planner.config import PlannerConfig
from apf_mav.planner.slots import (
    SLOT_MARGIN_RHO0,
    SLOT_SCALES,
    SLOT_SPACING,
    clear_scales,
    floor_scales,
    narrowed,
)

RHO_0 = 3.0


def cylinders(*specs: tuple[float, float, float]) -> Obstacles:
    return Obstacles.from_arrays(
        [(x, y) for x, y, _ in specs], [r for _, _, r in specs], [30.0] * len(specs),
        [False] * len(specs),
    )  # fmt: skip


def scales(obs: Obstacles, leader: list[float], offset: list[float]) -> float:
    return float(
        clear_scales(
            np.array([leader]), np.array([offset]), rho_0=RHO_0, obstacles=obs,
            index=PairIndex(obs), groups=None, slant_max=float(obs.slant.max()),
        )[0]
    )  # fmt: skip


def test_a_slot_keeps_its_offset_where_the_way_to_it_is_clear() -> None:
    obs = cylinders((0.0, 20.0, 1.0))
    assert scales(obs, [0.0, 0.0, 5.0], [-6.0, 0.0, 1.5]) == 1.0


@pytest.mark.parametrize("across", [4.0, 5.5, 6.5])
def test_a_slot_behind_an_obstacle_is_pulled_in_just_far_enough(across: float) -> None:
    """A cylinder beside the leader, across the way to the slot: the widest share of the
    offset whose whole way keeps rho_0/2 (the sampled paper distance over the slant)."""
    obs = cylinders((-across, -2.0, 1.0))
    leader, offset = [0.0, 0.0, 5.0], [-6.0, 0.0, 0.0]
    s = scales(obs, leader, offset)
    assert s in SLOT_SCALES and s < 1.0
    way = np.array(leader) + np.linspace(0, 1, 200)[:, None] * narrowed(
        np.array([offset]), np.array([s])
    )
    assert min_clearance(way, obs).min() >= SLOT_MARGIN_RHO0 * RHO_0 - 1e-9
    wider = SLOT_SCALES[SLOT_SCALES.index(s) - 1]
    wider_way = np.array(leader) + np.linspace(0, 1, 200)[:, None] * narrowed(
        np.array([offset]), np.array([wider])
    )
    assert min_clearance(wider_way, obs).min() < SLOT_MARGIN_RHO0 * RHO_0


def test_with_no_clear_way_the_slot_takes_the_narrowest_share() -> None:
    obs = cylinders((-2.5, -2.0, 1.0))  # beside the leader: even a quarter's way is close
    assert scales(obs, [0.0, 0.0, 5.0], [-6.0, 0.0, 0.0]) == SLOT_SCALES[-1]


def test_a_leader_not_seen_yet_keeps_its_followers_slots() -> None:
    """A nan leader position (no sample yet) has no way to sample: full share, as a clear
    way, whatever the obstacles."""
    obs = cylinders((-2.5, -2.0, 1.0))
    assert scales(obs, [float("nan")] * 3, [-6.0, 0.0, 0.0]) == 1.0


def test_narrowing_keeps_the_height_of_a_slot() -> None:
    out = narrowed(np.array([[-6.0, 2.0, 3.0]]), np.array([0.25]))
    np.testing.assert_allclose(out, [[-1.5, 0.5, 3.0]])


def _clear_scale_oracle(obs: Obstacles, leader: np.ndarray, offset: np.ndarray) -> float:
    """The rule of clear_scales for one follower, against every obstacle: the widest share
    whose way's samples (SLOT_SPACING apart) all keep the margin, or the leader's own."""
    comfort = SLOT_MARGIN_RHO0 * RHO_0
    longest = max(float(np.linalg.norm(narrowed(offset[None], np.array([s]))[0]))
                  for s in SLOT_SCALES)  # fmt: skip
    count = max(2, int(np.ceil(longest / SLOT_SPACING)) + 1)
    everyone = np.arange(len(obs))
    for s in SLOT_SCALES:
        cand = narrowed(offset[None], np.array([s]))[0]
        length = max(float(np.linalg.norm(cand)), 1e-12)
        t = np.minimum(np.arange(count) * SLOT_SPACING / length, 1.0)
        way = leader + t[:, None] * cand
        bounds = [
            float(np.min(paper_distance(np.array([p]), obs, np.zeros(len(obs), np.intp),
                                        everyone, cap=True)[0] / obs.slant))
            for p in way
        ]  # fmt: skip
        if min(bounds) >= min(comfort, bounds[0]) - 1e-9:
            return s
    return SLOT_SCALES[-1]


@pytest.mark.parametrize("dense_max", [0, 64], ids=["tree", "dense"])
def test_clear_scales_pairs_ways_with_every_obstacle_that_matters(dense_max: int) -> None:
    """Random cylinders and cones, formations at random (some slots straight above or below
    the leader): the pruned pairing (only the samples of each way that can come within the
    margin of an obstacle, the obstacles found by a neighbour search or all of them) gives
    the scales of the rule applied to every sample against every obstacle."""
    rng = np.random.default_rng(7)
    narrowed_any = 0
    for _ in range(30):
        m = 12
        obs = Obstacles.from_arrays(
            rng.uniform(-15, 15, (m, 2)), rng.uniform(0.5, 3.0, m), rng.uniform(4.0, 20.0, m),
            rng.random(m) < 0.4,
        )  # fmt: skip
        f = 6
        leaders = np.column_stack((rng.uniform(-12, 12, (f, 2)), rng.uniform(2.0, 22.0, f)))
        offsets = np.column_stack((rng.uniform(-8, 8, (f, 2)), rng.uniform(-3.0, 3.0, f)))
        offsets[0, :2] = 0.0  # straight above or below
        got = clear_scales(
            leaders, offsets, rho_0=RHO_0, obstacles=obs,
            index=PairIndex(obs, dense_max=dense_max), groups=None,
            slant_max=float(obs.slant.max()),
        )  # fmt: skip
        want = [_clear_scale_oracle(obs, leaders[i], offsets[i]) for i in range(f)]
        np.testing.assert_array_equal(got, want)
        narrowed_any += int((got < 1.0).sum())
    assert narrowed_any > 20  # the scenes do narrow slots, so the comparison means something


def _planner(**fields: object) -> Planner:
    cfg = PlannerConfig.model_validate({"method": "robust", **fields})
    obs = cylinders((-3.0, -2.0, 1.0))
    return Planner(cfg, obs, [100.0, 0.0, 5.0], np.array([[0.0, 0, 0], [-6.0, 0, 0]]))


def test_the_narrowed_slot_is_let_out_at_one_step_a_tick() -> None:
    planner = _planner()
    X = np.array([[0.0, 0.0, 5.0], [-6.0, 0.0, 5.0]])
    c, state = planner.step(FleetState(X), planner.initial_state())
    narrow = float(state.slot_scale[1])
    assert narrow < 1.0
    np.testing.assert_allclose(c.targets[1], [-6.0 * narrow, 0.0, 5.0])
    # past the obstacle the way is clear: the slot widens by d / |offset| a tick
    X = X + np.array([30.0, 0.0, 0.0])
    got = []
    for _ in range(5):
        c, state = planner.step(FleetState(X), state)
        got.append(float(state.slot_scale[1]))
    step = planner.config.step / 6.0
    np.testing.assert_allclose(got, [min(1.0, narrow + step * k) for k in range(1, 6)])
    # without the switch the slot is the offset, whatever is in the way
    off = _planner(narrow_slots=False)
    c, _ = off.step(FleetState(X - np.array([30.0, 0.0, 0.0])), off.initial_state())
    np.testing.assert_allclose(c.targets[1], [-6.0, 0.0, 5.0])


def test_a_follower_catches_up_in_the_open_and_past_one_obstacle_not_between_two() -> None:
    planner = _planner(narrow_slots=False)
    d = planner.config.step
    far = np.array([[50.0, 0.0, 5.0], [30.0, 0.0, 5.0]])  # 14 m behind its slot, in the open
    c, _ = planner.step(FleetState(far), planner.initial_state())
    assert c.step_length[1] == pytest.approx(2.0 * d) and c.step_length[0] == pytest.approx(d)
    # beside the cylinder (rho 1.5), 7 m behind its slot, its move taking it nearer
    near = np.array([[10.0, 0.0, 5.0], [-3.0, 0.0, 5.0]])
    c, _ = planner.step(FleetState(near), planner.initial_state())
    assert c.step_length[1] == pytest.approx(2.0 * d)
    alone = _planner(narrow_slots=False, catch_up_past_obstacles=False)
    c, _ = alone.step(FleetState(near), alone.initial_state())
    assert c.step_length[1] == pytest.approx(d)
    # in the gap between two cylinders it keeps to d
    cfg = PlannerConfig.model_validate({"method": "robust", "narrow_slots": False})
    gap = Planner(
        cfg, cylinders((-3.0, -2.0, 1.0), (-3.0, 2.0, 1.0)), [100.0, 0.0, 5.0],
        np.array([[0.0, 0, 0], [-6.0, 0, 0]]),
    )  # fmt: skip
    c, _ = gap.step(FleetState(near), gap.initial_state())
    assert c.step_length[1] == pytest.approx(d)
    off = _planner(narrow_slots=False, follower_catch_up=False)
    c, _ = off.step(FleetState(far), off.initial_state())
    assert c.step_length[1] == pytest.approx(d)


TABLE3 = np.array(
    [[0.0, 0, 0], [-3.0, 0, 1.5], [-3.0, 0, -1.5], [-6.0, 0, 3.0], [-6.0, 0, 0], [-6.0, 0, -3.0]]
)


def test_a_formation_narrows_no_further_than_its_slots_stay_apart() -> None:
    """Table 3's slots keep 2 m apart down to a share of 0.5 (f1 and f3, 1.5 m apart in
    height: √(1.5² + 1.5²) = 2.12 m; at 0.375 they are 1.88 m apart); 1.5 m allows 0.25."""
    leader_of = np.zeros(6, dtype=np.intp)
    follower = np.arange(6) != 0
    floor = floor_scales(TABLE3, leader_of, follower, np.full(6, 2.0))
    assert floor[0] == 0.5 and (floor[1:] == 1.0).all()
    assert floor_scales(TABLE3, leader_of, follower, np.full(6, 1.5))[0] == 0.25
    # slots nearer than the separation at full scale only keep what they have
    close = np.array([[0.0, 0, 0], [-1.0, 0, 0]])
    assert floor_scales(close, np.zeros(2, dtype=np.intp), np.array([False, True]),
                              np.full(2, 2.0))[0] == 1.0  # fmt: skip


def _column(*specs: tuple[float, float, float], together: bool) -> Planner:
    cfg = PlannerConfig.model_validate({"method": "robust", "narrow_together": together})
    offsets = np.array([[0.0, 0, 0], [-3.0, 0, 1.5], [-6.0, 0, 0]])
    return Planner(cfg, cylinders(*specs), [100.0, 0.0, 5.0], offsets)


def _settle(planner: Planner, X: np.ndarray, ticks: int = 60) -> list[np.ndarray]:
    """The followers' shares, tick by tick, with the formation held at ``X``."""
    state = planner.initial_state()
    out = []
    for _ in range(ticks):
        _, state = planner.step(FleetState(X), state)
        out.append(state.slot_scale[1:].copy())
    return out


def test_a_formation_narrows_as_one_gradually_and_never_under_its_floor() -> None:
    X = np.array([[0.0, 0, 5], [-3.0, 0, 6.5], [-6.0, 0, 5]])
    rate = PlannerConfig().step / 6.0  # one step a tick at the widest slot
    # a cylinder across the rear follower's way only: alone, it narrows at once to 0.5
    alone = _settle(_column((-5.5, -0.6, 0.4), together=False), X, 1)
    assert alone[0].tolist() == [1.0, 0.5]
    # together: both, by at most one step a tick, to the 0.5 the rear one needs
    got = np.array(_settle(_column((-5.5, -0.6, 0.4), together=True), X))
    assert (got[:, 0] == got[:, 1]).all()
    np.testing.assert_allclose(np.diff(np.concatenate(([1.0], got[:, 0]))).min(), -rate)
    assert got[-1].tolist() == [0.5, 0.5]
    # one across both ways: each alone goes to 0.25; together the floor, 0.5, holds
    assert _settle(_column((-2.5, -0.6, 0.4), together=False), X, 1)[0].tolist() == [0.25, 0.25]
    held = _column((-2.5, -0.6, 0.4), together=True)
    assert _settle(held, X)[-1].tolist() == [0.5, 0.5]
    # it looks one formation length ahead along the leader's last step: flying east at a
    # cylinder 4 m ahead of the leader, off its own way to its slots, it starts narrowing
    ahead = _column((4.0, -0.6, 0.4), together=True)
    state = ahead.initial_state()
    _, state = ahead.step(FleetState(X - np.array([0.1, 0, 0])), state)
    _, state = ahead.step(FleetState(X), state)
    assert state.slot_scale[2] < 1.0
    still = _column((4.0, -0.6, 0.4), together=True)
    assert _settle(still, X, 2)[-1].tolist() == [1.0, 1.0]  # at rest: nothing ahead
    # flying straight at a cylinder whose side is one formation length ahead: the point
    # ahead lies inside it, and that counts as not clear (not "as clear as the leader")
    head_on = _column((6.5, 0.0, 1.0), together=True)
    state = head_on.initial_state()
    _, state = head_on.step(FleetState(X - np.array([0.1, 0, 0])), state)
    _, state = head_on.step(FleetState(X), state)
    assert state.slot_scale[2] < 1.0
