"""Obstacle geometry: the paper's distance, the true clearance, their gradients, pair pruning.

Checked against the independent scalar reference (``tests/scalar_reference.py``), against
central finite differences, and with hypothesis properties.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from apf_mav.core import geometry
from apf_mav.core.geometry import FloatArray, Obstacles, PairIndex
from tests.support import scalar_reference as ref

SEED = 1234
FD_REL = 1e-5
FD_ABS = 1e-9


def to_obstacles(obs: list[ref.Obstacle]) -> Obstacles:
    return Obstacles.from_arrays(*ref.obstacle_arrays(obs))


def mixed_obstacles(rng: np.random.Generator, m: int, spread: float = 50.0) -> list[ref.Obstacle]:
    return [ref.random_obstacle(rng, cone=bool(j % 2), spread=spread) for j in range(m)]


def assert_fd_close(analytic: FloatArray, numeric: FloatArray, floor: float = FD_ABS) -> None:
    """|analytic − numeric| < FD_REL |analytic| + floor, row by row."""
    err = np.linalg.norm(analytic - numeric, axis=1)
    bound = FD_REL * np.linalg.norm(analytic, axis=1) + floor
    worst = int(np.argmax(err / bound))
    assert np.all(err < bound), (
        f"row {worst}: analytic {analytic[worst]} vs FD {numeric[worst]} (err {err[worst]:.3g})"
    )


def batch(
    rng: np.random.Generator, n: int, spread: float = 55.0
) -> FloatArray:
    pts = np.empty((n, 3))
    pts[:, :2] = rng.uniform(-spread, spread, (n, 2))
    pts[:, 2] = rng.uniform(-10.0, 50.0, n)
    return pts


def near_batch(rng: np.random.Generator, obs: list[ref.Obstacle], per: int) -> FloatArray:
    """Points scattered close around each obstacle (inside, near, far, above)."""
    rows = []
    for o in obs:
        for _ in range(per):
            phi = rng.uniform(0, 2 * math.pi)
            rxy = rng.uniform(0.0, o.r + 5.0)
            z = rng.uniform(o.h - 12.0, o.h + 4.0)
            rows.append((o.cx + rxy * math.cos(phi), o.cy + rxy * math.sin(phi), z))
    return np.array(rows, dtype=float)


# ----------------------------------------------------------------------------------------
# Vectorised == scalar reference


@pytest.mark.parametrize("cap", [False, True])
def test_paper_distance_matches_reference_on_dense_batch(cap: bool) -> None:
    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 12)
    points = np.vstack([batch(rng, 20), near_batch(rng, obs, 3)])
    o = to_obstacles(obs)
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    rho, grad = geometry.paper_distance(points, o, pi, pj, cap=cap)
    for p in range(len(pi)):
        r_ref, g_ref = ref.paper_rho(points[pi[p]], obs[pj[p]], cap=cap)
        if math.isinf(r_ref):
            assert rho[p] == math.inf
            np.testing.assert_array_equal(grad[p], 0.0)
        else:
            assert rho[p] == pytest.approx(r_ref, rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(grad[p], g_ref, rtol=1e-12, atol=1e-12)


def test_clearance_matches_reference_on_dense_batch() -> None:
    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 12)
    points = np.vstack([batch(rng, 20), near_batch(rng, obs, 6)])
    o = to_obstacles(obs)
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    dist, normal = geometry.clearance(points, o, pi, pj)
    n_inside = 0
    for p in range(len(pi)):
        d_ref, g_ref = ref.clearance(points[pi[p]], obs[pj[p]])
        n_inside += d_ref < 0
        assert dist[p] == pytest.approx(d_ref, rel=1e-10, abs=1e-10)
        np.testing.assert_allclose(normal[p], g_ref, rtol=1e-9, atol=1e-9)
    assert n_inside > 5  # the batch exercises the inside branch too


def test_clearance_distance_is_the_distance_of_clearance() -> None:
    """The normal-free distance gives exactly clearance's dist, branch by branch."""
    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 12)
    points = np.vstack([batch(rng, 40), near_batch(rng, obs, 20)])
    o = to_obstacles(obs)
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    dist, _ = geometry.clearance(points, o, pi, pj)
    got = geometry.clearance_distance(points, o, pi, pj)
    np.testing.assert_array_equal(got, dist)
    g = geometry.pair_geometry(points, o, pi, pj)
    above, inside = g.dz > 0, dist < 0
    for cone in (False, True):
        kind = o.is_cone[pj] == cone
        assert (kind & above).sum() > 10 and (kind & inside).sum() > 10 and (kind & ~above).any()


def test_min_clearance_is_minimum_over_obstacles() -> None:
    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 7)
    points = np.vstack([batch(rng, 10), near_batch(rng, obs, 2)])
    got = geometry.min_clearance(points, to_obstacles(obs))
    want = [min(ref.clearance(p, o)[0] for o in obs) for p in points]
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------------------------------
# Gradients against central finite differences


def _fd_paper(
    obs: list[ref.Obstacle], points: FloatArray, j: NDArray[np.intp], scale: FloatArray, cap: bool
) -> tuple[FloatArray, FloatArray]:
    o = to_obstacles(obs)
    pi = np.arange(len(points), dtype=np.intp)

    def rho_of(x: FloatArray) -> FloatArray:
        return geometry.paper_distance(x, o, pi, j, cap=cap)[0]

    _, grad = geometry.paper_distance(points, o, pi, j, cap=cap)
    return grad, ref.fd_gradient(rho_of, points, 1e-4 * np.minimum(scale, 1.0))


@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
@pytest.mark.parametrize(
    ("above", "rho_lo", "rho_hi"),
    [(False, 0.01, 0.2), (False, 0.2, 3.0), (True, 0.01, 0.2), (True, 0.2, 3.0)],
    ids=["below-near", "below-far", "above-near", "above-far"],
)
def test_paper_distance_gradient_is_finite_difference(
    cone: bool, above: bool, rho_lo: float, rho_hi: float
) -> None:
    rng = np.random.default_rng(SEED)
    obs = [ref.random_obstacle(rng, cone) for _ in range(8)]
    pts, scale, js = [], [], []
    for s in range(80):
        p, sc = ref.sample_paper_region(rng, obs[s % 8], rho_lo, rho_hi, above)
        pts.append(p)
        scale.append(sc)
        js.append(s % 8)
    points = np.array(pts)
    grad, fd = _fd_paper(obs, points, np.array(js, dtype=np.intp), np.array(scale), cap=True)
    assert_fd_close(grad, fd)
    # The sampler put the points where it says: ρ in range (ρ itself, not only its slope).
    rho = np.array([ref.paper_rho(p, obs[j], cap=True)[0] for p, j in zip(pts, js, strict=True)])
    assert np.all((rho >= rho_lo - 1e-12) & (rho <= rho_hi + 1e-12))


@pytest.mark.parametrize(
    ("cone", "region"),
    [(False, r) for r in ref.CYLINDER_REGIONS] + [(True, r) for r in ref.CONE_REGIONS],
)
def test_clearance_gradient_is_finite_difference(cone: bool, region: str) -> None:
    rng = np.random.default_rng(SEED)
    obs = [ref.random_obstacle(rng, cone) for _ in range(8)]
    samples = [ref.sample_clearance_region(rng, obs[s % 8], region) for s in range(60)]
    points = np.array([p for p, _ in samples])
    scale = np.array([sc for _, sc in samples])
    j = np.arange(60, dtype=np.intp) % 8
    pi = np.arange(60, dtype=np.intp)
    o = to_obstacles(obs)

    def dist_of(x: FloatArray) -> FloatArray:
        return geometry.clearance(x, o, pi, j)[0]

    dist, normal = geometry.clearance(points, o, pi, j)
    fd = ref.fd_gradient(dist_of, points, 1e-4 * np.minimum(scale, 1.0))
    assert_fd_close(normal, fd)
    # A distance function's gradient is a unit vector (away from the axis singularity).
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, rtol=1e-12)
    inside = region.startswith("inside")
    assert np.all(dist < 0) if inside else np.all(dist > 0)


# ----------------------------------------------------------------------------------------
# Pair pruning: the k-d tree path equals the dense pass


def test_pair_index_uses_tree_above_dense_max_and_keeps_every_pair_in_reach() -> None:
    rng = np.random.default_rng(SEED)
    m = geometry.DENSE_MAX_OBSTACLES + 12
    obs = mixed_obstacles(rng, m, spread=40.0)
    o = to_obstacles(obs)
    points = np.vstack([batch(rng, 30, spread=45.0), near_batch(rng, obs[:10], 2)])
    index = PairIndex(o)
    assert not index.dense
    reach = 3.0
    pi, pj = index.pairs(points, reach)
    assert len(pi) < len(points) * m  # it prunes
    kept = set(zip(pi.tolist(), pj.tolist(), strict=True))
    for cap in (False, True):
        di, dj = geometry.dense_pairs(len(points), m)
        rho, _ = geometry.paper_distance(points, o, di, dj, cap=cap)
        dist, _ = geometry.clearance(points, o, di, dj)
        needed = (rho <= reach) | (dist <= reach)
        missing = {(int(a), int(b)) for a, b in zip(di[needed], dj[needed], strict=True)} - kept
        assert not missing


def test_near_pairs_is_a_superset_of_pairs_within_reach() -> None:
    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 10, spread=10.0)
    o = to_obstacles(obs)
    points = np.vstack([batch(rng, 40, spread=15.0), near_batch(rng, obs, 8)])
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    dist, _ = geometry.clearance(points, o, pi, pj)
    for reach in (0.5, 3.0):
        flagged = geometry.near_pairs(points, o, pi, pj, reach)
        assert np.all(flagged[dist < reach])
        assert not np.all(flagged)  # it does prune something


def test_pair_index_groups_never_pair_across_groups() -> None:
    rng = np.random.default_rng(SEED)
    m = geometry.DENSE_MAX_OBSTACLES + 4
    obs = mixed_obstacles(rng, m, spread=20.0)
    o = to_obstacles(obs)
    obstacle_group = (np.arange(m) % 2).astype(np.intp)
    points = np.vstack([batch(rng, 20, spread=20.0), near_batch(rng, obs[:6], 2)])
    drone_group = (np.arange(len(points)) % 2).astype(np.intp)
    pi, pj = PairIndex(o, groups=obstacle_group).pairs(points, 3.0, drone_group)
    assert len(pi) > 0
    np.testing.assert_array_equal(drone_group[pi], obstacle_group[pj])
    kept = set(zip(pi.tolist(), pj.tolist(), strict=True))
    di, dj = geometry.dense_pairs(len(points), m)
    rho, _ = geometry.paper_distance(points, o, di, dj, cap=True)
    same = drone_group[di] == obstacle_group[dj]
    needed = same & (rho <= 3.0)
    assert {(int(a), int(b)) for a, b in zip(di[needed], dj[needed], strict=True)} <= kept
    # Drone pairs within groups only, and all of them within reach.
    i, k = geometry.drone_pairs(points, 3.0, drone_group)
    np.testing.assert_array_equal(drone_group[i], drone_group[k])
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    n = len(points)
    want = {
        (a, b)
        for a in range(n)
        for b in range(a + 1, n)
        if d[a, b] <= 3.0 and drone_group[a] == drone_group[b]
    }
    assert want <= set(zip(i.tolist(), k.tolist(), strict=True))


def test_pair_index_dense_path_is_dense_pairs() -> None:
    rng = np.random.default_rng(SEED)
    o = to_obstacles(mixed_obstacles(rng, 5))
    points = batch(rng, 4)
    pi, pj = PairIndex(o).pairs(points, 3.0)
    di, dj = geometry.dense_pairs(4, 5)
    np.testing.assert_array_equal(pi, di)
    np.testing.assert_array_equal(pj, dj)


def test_dense_pairs_layout_is_drone_major() -> None:
    pi, pj = geometry.dense_pairs(3, 2)
    assert pi.tolist() == [0, 0, 1, 1, 2, 2]
    assert pj.tolist() == [0, 1, 0, 1, 0, 1]


def test_drone_pairs_tree_path_matches_all_pairs_within_reach() -> None:
    rng = np.random.default_rng(SEED)
    points = rng.uniform(0.0, 20.0, (100, 3))  # > 64: the k-d tree path
    i, k = geometry.drone_pairs(points, 3.0)
    got = set(zip(i.tolist(), k.tolist(), strict=True))
    assert all(a < b for a, b in got)
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    want = {(a, b) for a in range(100) for b in range(a + 1, 100) if d[a, b] <= 3.0}
    assert want <= got


# ----------------------------------------------------------------------------------------
# Zero and degenerate cases


@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_drone_on_axis_has_finite_distance_and_gradient(cone: bool) -> None:
    ob = ref.Obstacle(3.0, -2.0, 2.0, 10.0, cone)
    o = to_obstacles([ob])
    points = np.array([[3.0, -2.0, 4.0]])
    pi = pj = np.zeros(1, dtype=np.intp)
    rho, grad = geometry.paper_distance(points, o, pi, pj)
    dist, normal = geometry.clearance(points, o, pi, pj)
    assert rho[0] == pytest.approx(-ob.radius_at(4.0))
    assert np.all(np.isfinite(grad)) and np.all(np.isfinite(normal))
    np.testing.assert_array_equal(grad[0, :2], 0.0)  # no horizontal direction on the axis
    assert dist[0] < 0
    assert np.isfinite(dist[0])


def test_no_obstacles_and_empty_fleet() -> None:
    empty = Obstacles.empty()
    assert len(empty) == 0
    points = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    pi, pj = geometry.dense_pairs(2, 0)
    rho, grad = geometry.paper_distance(points, empty, pi, pj, cap=True)
    dist, normal = geometry.clearance(points, empty, pi, pj)
    assert rho.shape == (0,) and grad.shape == (0, 3)
    assert dist.shape == (0,) and normal.shape == (0, 3)
    np.testing.assert_array_equal(geometry.min_clearance(points, empty), np.inf)
    pi, pj = PairIndex(empty).pairs(points, 3.0)
    assert len(pi) == len(pj) == 0
    # An empty fleet against real obstacles, on both index paths.
    rng = np.random.default_rng(SEED)
    none = np.zeros((0, 3))
    for m in (3, geometry.DENSE_MAX_OBSTACLES + 2):
        o = to_obstacles(mixed_obstacles(rng, m))
        pi, pj = PairIndex(o).pairs(none, 3.0)
        assert len(pi) == 0
        assert geometry.min_clearance(none, o).shape == (0,)
    assert len(geometry.drone_pairs(none, 3.0)[0]) == 0


def test_check_points_names_the_shape() -> None:
    with pytest.raises(ValueError, match=r"shape \(n, 3\), got \(4,\)"):
        geometry.check_points(np.zeros(4))


# ----------------------------------------------------------------------------------------
# Properties (hypothesis)

coord = st.floats(-30.0, 30.0, allow_nan=False, allow_infinity=False)
obstacle_st = st.builds(
    ref.Obstacle,
    cx=st.floats(-5.0, 5.0),
    cy=st.floats(-5.0, 5.0),
    r=st.floats(0.5, 6.0),
    h=st.floats(2.0, 30.0),
    cone=st.booleans(),
)


def _one(ob: ref.Obstacle, p: tuple[float, float, float]) -> tuple[float, float]:
    o = to_obstacles([ob])
    idx = np.zeros(1, dtype=np.intp)
    pts = np.array([p], dtype=float)
    rho = float(geometry.paper_distance(pts, o, idx, idx)[0][0])
    dist = float(geometry.clearance(pts, o, idx, idx)[0][0])
    return rho, dist


@settings(max_examples=300, deadline=None)
@given(ob=obstacle_st, x=coord, y=coord, z=st.floats(-10.0, 40.0))
def test_clearance_sign_agrees_with_point_in_solid(
    ob: ref.Obstacle, x: float, y: float, z: float
) -> None:
    _, dist = _one(ob, (x, y, z))
    # Keep off the surface itself, where the sign is a matter of rounding.
    assume(abs(ref.clearance((x, y, z), ob)[0]) > 1e-9)
    if ref.inside((x, y, z), ob):
        assert dist < 0
    else:
        assert dist >= 0


@settings(max_examples=300, deadline=None)
@given(ob=obstacle_st, x=coord, y=coord, z=st.floats(-10.0, 40.0))
def test_clearance_at_most_paper_distance_below_the_top(
    ob: ref.Obstacle, x: float, y: float, z: float
) -> None:
    """Outside the solid and below its top, the Euclidean clearance ≤ the horizontal ρ.

    (Inside, the paper's ρ is not a depth — a cylinder's cap can be nearer than its side —
    so the inequality is only claimed outside.)
    """
    assume(z <= ob.h and not ref.inside((x, y, z), ob))
    rho, dist = _one(ob, (x, y, z))
    assert dist <= rho + 1e-9


@settings(max_examples=300, deadline=None)
@given(
    ob=obstacle_st,
    phi=st.floats(0.0, 2 * math.pi),
    beyond=st.floats(0.0, 10.0),
    eps=st.floats(1e-9, 1e-5),
)
def test_capped_paper_distance_is_continuous_at_the_top(
    ob: ref.Obstacle, phi: float, beyond: float, eps: float
) -> None:
    """Across z = h the capped ρ jumps by no more than the step (Lipschitz 1 in z + slope).

    Only outside the rim: straight over a cylinder's cap the point below is inside the
    solid, where ρ < 0 and the top distance ≥ 0 cannot meet.
    """
    top = 0.0 if ob.cone else ob.r
    rxy = top + beyond
    x, y = ob.cx + rxy * math.cos(phi), ob.cy + rxy * math.sin(phi)
    o = to_obstacles([ob])
    idx = np.zeros(2, dtype=np.intp)
    pts = np.array([[x, y, ob.h - eps], [x, y, ob.h + eps]])
    rho, _ = geometry.paper_distance(pts, o, np.arange(2, dtype=np.intp), idx, cap=True)
    slope = ob.r / ob.h if ob.cone else 0.0
    assert abs(rho[1] - rho[0]) <= (1.0 + slope) * 2 * eps + 1e-9
    uncapped, _ = geometry.paper_distance(pts, o, np.arange(2, dtype=np.intp), idx)
    assert uncapped[1] == math.inf  # the paper's own ρ is ∞ above the top


def test_mission_validation_clearance_agrees_with_geometry() -> None:
    """The mission validator's scalar clearance (0 inside) is the planner's, clipped at 0."""
    from apf_mav.mission import Obstacle as MissionObstacle
    from apf_mav.mission import obstacle_clearance

    rng = np.random.default_rng(SEED)
    obs = mixed_obstacles(rng, 8)
    o = to_obstacles(obs)
    points = np.vstack([batch(rng, 10), near_batch(rng, obs, 10)])
    pi, pj = geometry.dense_pairs(len(points), len(obs))
    dist, _ = geometry.clearance(points, o, pi, pj)
    specs = [
        MissionObstacle.model_validate(
            {"type": "cone" if ob.cone else "cylinder", "center": (ob.cx, ob.cy),
             "radius": ob.r, "height": ob.h}
        )
        for ob in obs
    ]  # fmt: skip
    for p in range(len(pi)):
        got = obstacle_clearance(specs[int(pj[p])], points[int(pi[p])].tolist())
        assert got == pytest.approx(max(float(dist[p]), 0.0), rel=1e-10, abs=1e-10)
