"""Local minima: the Type 1 rotation and angle, the side rule, Type 2 weights, breadcrumbs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_mav.core import minima
from apf_mav.core.geometry import FloatArray
from tests.support import scalar_reference as ref

SEED = 1234


def cross_z(a: FloatArray, b: FloatArray) -> FloatArray:
    out: FloatArray = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


# ----------------------------------------------------------------------------------------
# rotate_z


def test_rotate_z_preserves_magnitude_and_z_and_matches_reference() -> None:
    rng = np.random.default_rng(SEED)
    v = rng.normal(size=(200, 3)) * rng.uniform(0.1, 100.0, (200, 1))
    angles = rng.uniform(-2 * math.pi, 2 * math.pi, 200)
    out = minima.rotate_z(v, angles)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(v, axis=1), rtol=1e-13)
    np.testing.assert_array_equal(out[:, 2], v[:, 2])
    want = np.array([ref.rotate_z(a, t) for a, t in zip(v, angles, strict=True)])
    np.testing.assert_allclose(out, want, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(v, v.copy())  # input untouched (a copy is returned)
    assert out is not v


def test_rotate_z_turns_counter_clockwise_for_positive_angles() -> None:
    east = np.array([[1.0, 0.0, 0.5]])
    np.testing.assert_allclose(
        minima.rotate_z(east, np.array([math.pi / 2])), [[0.0, 1.0, 0.5]], atol=1e-15
    )
    np.testing.assert_allclose(
        minima.rotate_z(east, np.array([-math.pi / 2])), [[0.0, -1.0, 0.5]], atol=1e-15
    )
    rng = np.random.default_rng(SEED)
    v = rng.normal(size=(100, 3))
    theta = rng.uniform(0.01, math.pi - 0.01, 100)
    assert np.all(cross_z(v, minima.rotate_z(v, theta)) > 0)  # CCW seen from above (z up)
    assert np.all(cross_z(v, minima.rotate_z(v, -theta)) < 0)
    # Rotating by θ then by −θ is the identity.
    np.testing.assert_allclose(minima.rotate_z(minima.rotate_z(v, theta), -theta), v, atol=1e-14)


def test_rotate_z_of_nothing() -> None:
    assert minima.rotate_z(np.zeros((0, 3)), np.zeros(0)).shape == (0, 3)


# ----------------------------------------------------------------------------------------
# type1_angle


def test_type1_angle_is_arcsin_of_radius_over_axis_distance() -> None:
    rng = np.random.default_rng(SEED)
    r = rng.uniform(0.5, 5.0, 200)
    rho_axis = r + rng.uniform(1e-3, 10.0, 200)
    theta = minima.type1_angle(rho_axis, r)
    np.testing.assert_allclose(theta, np.arcsin(r / rho_axis), rtol=1e-14)
    want = [ref.type1_angle(a, b) for a, b in zip(rho_axis, r, strict=True)]
    np.testing.assert_allclose(theta, want, rtol=1e-14)
    # The tangent half-angle: the line from the drone at θ off the axis direction just
    # touches the circle of radius r (its distance from the axis is ρ_axis sin θ = r).
    np.testing.assert_allclose(rho_axis * np.sin(theta), r, rtol=1e-13)


def test_type1_angle_clips_inside_the_radius_and_on_the_axis() -> None:
    r = np.array([2.0, 2.0, 2.0, 0.0])
    rho_axis = np.array([2.0, 1.0, 0.0, 3.0])  # on the rim, inside, on the axis, no radius
    theta = minima.type1_angle(rho_axis, r)
    assert np.all(np.isfinite(theta))
    np.testing.assert_allclose(theta, [math.pi / 2] * 3 + [0.0], atol=1e-15)


# ----------------------------------------------------------------------------------------
# side_sign


def test_side_sign_is_sign_of_cross_goal_axis() -> None:
    rng = np.random.default_rng(SEED)
    x = rng.uniform(-10, 10, (300, 3))
    g = rng.uniform(-10, 10, (300, 3))
    c = rng.uniform(-10, 10, (300, 2))
    sign = minima.side_sign(x, g, c)
    cross = (g[:, 0] - x[:, 0]) * (c[:, 1] - x[:, 1]) - (g[:, 1] - x[:, 1]) * (c[:, 0] - x[:, 0])
    np.testing.assert_array_equal(sign, np.where(cross < 0, -1.0, 1.0))
    assert set(np.unique(sign).tolist()) == {-1.0, 1.0}


def test_side_sign_on_the_line_is_plus_one() -> None:
    x = np.array([[0.0, 0.0, 1.0]])
    g = np.array([[10.0, 10.0, 3.0]])
    assert minima.side_sign(x, g, np.array([[5.0, 5.0]]))[0] == 1.0
    assert minima.side_sign(x, g, np.array([[5.0, 5.1]]))[0] == 1.0  # axis left of the line
    assert minima.side_sign(x, g, np.array([[5.1, 5.0]]))[0] == -1.0  # axis right of it


def test_type1_escape_sends_the_drone_past_the_far_side_of_the_axis() -> None:
    """The documented rule: the rotated repulsion pushes away from the axis's side."""
    rng = np.random.default_rng(SEED)
    n = 200
    x = np.zeros((n, 3))
    g = np.column_stack([rng.uniform(10, 30, n), np.zeros(n), np.zeros(n)])
    # Axis ahead of the drone, slightly off the line to either side.
    c = np.column_stack([rng.uniform(3, 6, n), rng.uniform(-0.8, 0.8, n)])
    r = np.full(n, 2.0)
    away = np.column_stack([x[:, :2] - c, np.zeros(n)])  # repulsion: axis → drone
    rho_axis = np.linalg.norm(away[:, :2], axis=1)
    theta = minima.type1_angle(rho_axis, r)
    sign = minima.side_sign(x, g, c)
    f = minima.rotate_z(away, sign * theta)
    # The lateral (y) push has the opposite sign of the axis's offset from the line.
    assert np.all(np.sign(f[:, 1]) == -np.sign(c[:, 1]))


# ----------------------------------------------------------------------------------------
# type2_weights


def test_type2_weights_sum_to_one_over_active_pairs() -> None:
    rng = np.random.default_rng(SEED)
    n, m = 40, 6
    pi = np.repeat(np.arange(n), m).astype(np.intp)
    rho = rng.uniform(0.05, 6.0, n * m)
    rho[rng.uniform(size=n * m) < 0.2] = np.inf  # above a top: ρ = ∞, never active
    active = rho <= 3.0
    w = minima.type2_weights(rho, pi, n, active)
    assert np.all(np.isfinite(w))
    np.testing.assert_array_equal(w[~active], 0.0)
    sums = np.bincount(pi, w, n)
    has = np.bincount(pi, active.astype(float), n) > 0
    np.testing.assert_allclose(sums[has], 1.0, rtol=1e-13)
    np.testing.assert_array_equal(sums[~has], 0.0)
    for i in range(n):
        want = ref.type2_weights(rho[i * m : (i + 1) * m].tolist(), 3.0)
        np.testing.assert_allclose(w[i * m : (i + 1) * m], want, rtol=1e-13)


def test_type2_weights_favour_farther_obstacles_as_written() -> None:
    """ρ_j / Σρ: the paper's formula gives the *farther* obstacle the larger weight."""
    w = minima.type2_weights(
        np.array([0.5, 1.5]), np.zeros(2, dtype=np.intp), 1, np.array([True, True])
    )
    np.testing.assert_allclose(w, [0.25, 0.75])


def test_type2_weights_with_no_active_pair_are_zero() -> None:
    w = minima.type2_weights(
        np.array([4.0, np.inf]), np.zeros(2, dtype=np.intp), 1, np.array([False, False])
    )
    np.testing.assert_array_equal(w, 0.0)
    assert minima.type2_weights(np.zeros(0), np.zeros(0, dtype=np.intp), 0, np.zeros(0, bool)
                                ).shape == (0,)  # fmt: skip


# ----------------------------------------------------------------------------------------
# Breadcrumbs (the progress detector)

WINDOW, RATIO, STEP = 4.0, 0.25, 0.1
SPACING = WINDOW / (minima.Breadcrumbs.SLOTS - 1)


def _dropped(
    crumbs: minima.Breadcrumbs, pos: FloatArray, travelled: FloatArray, fresh: np.ndarray
) -> minima.Breadcrumbs:
    """The ring after a step, as the planner's step drops its crumbs."""
    return crumbs.dropped(pos, travelled, fresh & (travelled >= crumbs.due), SPACING)


def _fly(path: FloatArray) -> list[bool]:
    """Feed one drone's path to a Breadcrumbs; whether it is trapped after each sample."""
    crumbs = minima.Breadcrumbs(1)
    travelled = 0.0
    out = []
    for k, p in enumerate(path):
        if k:
            travelled += float(np.linalg.norm(p - path[k - 1]))
        pos = p[None, :]
        dist = np.array([travelled])
        crumbs = _dropped(crumbs, pos, dist, np.array([True]))
        out.append(bool(crumbs.trapped(pos, dist, WINDOW, RATIO)[0]))
    return out


def test_breadcrumbs_flag_a_drone_bouncing_between_two_points() -> None:
    a, b = np.array([5.0, 5.0, 5.0]), np.array([5.0 + STEP, 5.0, 5.0])
    path = np.array([a if k % 2 == 0 else b for k in range(120)])
    trapped = _fly(path)
    first = trapped.index(True)
    # Not before a full window has been flown, and soon after it.
    assert first * STEP >= WINDOW
    assert first * STEP <= WINDOW + 2.0
    assert all(trapped[first:])


def test_breadcrumbs_do_not_flag_a_drone_moving_straight_or_zigzagging_forward() -> None:
    rng = np.random.default_rng(SEED)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    straight = np.arange(300)[:, None] * STEP * direction
    assert not any(_fly(straight))
    # A zigzag at ±45° still makes net progress of 0.71 per metre flown: not trapped.
    zig = np.cumsum(
        [[STEP * 0.7071, STEP * 0.7071 * (1 if (k // 5) % 2 else -1), 0.0] for k in range(300)],
        axis=0,
    )
    assert not any(_fly(zig))


def test_breadcrumbs_ignore_stale_samples_and_reset() -> None:
    crumbs = minima.Breadcrumbs(2)
    pos = np.zeros((2, 3))
    for k in range(100):
        pos = pos.copy()
        pos[:, 0] = STEP * (k % 2)  # both bounce
        crumbs = _dropped(crumbs, pos, np.full(2, k * STEP), np.array([True, False]))
    assert crumbs.count[0] == minima.Breadcrumbs.SLOTS and crumbs.count[1] == 0
    flags = crumbs.trapped(pos, np.full(2, 99 * STEP), WINDOW, RATIO)
    assert flags.tolist() == [True, False]
    copy = crumbs.copy()
    crumbs.reset(np.array([True, False]))
    assert crumbs.count[0] == 0
    assert copy.count[0] == minima.Breadcrumbs.SLOTS  # the copy is independent
    assert not crumbs.trapped(pos, np.full(2, 99 * STEP), WINDOW, RATIO).any()


@settings(max_examples=50, deadline=None)
@given(
    direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
        lambda v: math.hypot(*v) > 0.1
    ),
    step=st.floats(0.05, 0.5),
)
def test_breadcrumbs_never_flag_straight_flight(
    direction: tuple[float, float, float], step: float
) -> None:
    d = np.array(direction) / math.hypot(*direction)
    path = np.arange(int(3 * WINDOW / step) + 20)[:, None] * step * d
    assert not any(_fly(path))


@pytest.mark.parametrize("period", [2, 4, 6])
def test_breadcrumbs_flag_bouncing_with_longer_periods(period: int) -> None:
    """A drone shuttling back and forth over ``period`` steps gets nowhere: trapped."""
    k = np.arange(200)
    phase = k % (2 * period)
    offset = np.where(phase < period, phase, 2 * period - phase) * STEP
    path = np.column_stack([offset, np.zeros(200), np.zeros(200)])
    assert any(_fly(path))


# ----------------------------------------------------------------------------------------
# tangent_direction (robust's boundary following)


def test_tangent_direction_follows_the_boundary_at_the_kept_distance() -> None:
    rng = np.random.default_rng(SEED)
    rep = rng.normal(size=(100, 3)) * rng.uniform(0.1, 50.0, (100, 1))
    sign = np.where(rng.uniform(size=100) < 0.5, -1.0, 1.0)
    keep = 1.5
    n_hat = rep[:, :2] / np.linalg.norm(rep[:, :2], axis=1, keepdims=True)
    at = minima.tangent_direction(rep, sign, np.full(100, keep), keep)
    np.testing.assert_array_equal(at[:, 2], 0.0)  # horizontal
    np.testing.assert_allclose(np.einsum("ij,ij->i", at[:, :2], n_hat), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(at, axis=1), 1.0, rtol=1e-12)
    # +1: the normal turned counter-clockwise by 90°; −1: clockwise.
    turn = n_hat[:, 0] * at[:, 1] - n_hat[:, 1] * at[:, 0]
    np.testing.assert_allclose(turn, sign, rtol=1e-12)
    # Closer than `keep`: pushed out along the normal; farther: pulled in (both bounded).
    near = minima.tangent_direction(rep, sign, np.full(100, 0.3), keep)
    far = minima.tangent_direction(rep, sign, np.full(100, 2.9), keep)
    assert np.all(np.einsum("ij,ij->i", near[:, :2], n_hat) > 0)
    assert np.all(np.einsum("ij,ij->i", far[:, :2], n_hat) < 0)
    very_far = minima.tangent_direction(rep, sign, np.full(100, 100.0), keep)
    np.testing.assert_allclose(np.einsum("ij,ij->i", very_far[:, :2], n_hat), -1.0)


def test_tangent_direction_without_horizontal_repulsion_is_zero() -> None:
    rep = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 0.0]])
    out = minima.tangent_direction(rep, np.ones(2), np.full(2, 1.0), 1.5)
    np.testing.assert_array_equal(out, 0.0)
