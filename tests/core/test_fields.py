"""Potentials and forces: every force is −∇ of its potential; vectorised == scalar reference.

The parameters are the paper's Table 1 (K_att 1, K_obs 10, K_rep 5, ρ_0 = ρ_rep0 = 3 m,
ℜ = 0.7). Samples are seeded (``np.random.default_rng(1234)``) and kept away from the
discontinuity at z = h, from ρ = ρ_0, from the axis and from the target itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from apf_mav.core import fields, geometry
from apf_mav.core.geometry import FloatArray, Obstacles, PairIndex
from tests.support import scalar_reference as ref

SEED = 1234
K_ATT, K_OBS, K_REP = 1.0, 10.0, 5.0
RHO_0 = RHO_REP0 = 3.0
RE = 0.7
FD_REL = 1e-5
FD_ABS = 1e-9


def to_obstacles(obs: list[ref.Obstacle]) -> Obstacles:
    return Obstacles.from_arrays(*ref.obstacle_arrays(obs))


def assert_fd_close(analytic: FloatArray, numeric: FloatArray, floor: float = FD_ABS) -> None:
    """|analytic − numeric| < FD_REL |analytic| + floor, row by row."""
    err = np.linalg.norm(analytic - numeric, axis=1)
    bound = FD_REL * np.linalg.norm(analytic, axis=1) + floor
    worst = int(np.argmax(err / bound))
    assert np.all(err < bound), (
        f"row {worst}: analytic {analytic[worst]} vs FD {numeric[worst]} (err {err[worst]:.3g})"
    )


def random_directions(rng: np.random.Generator, n: int) -> FloatArray:
    v = rng.normal(size=(n, 3))
    out: FloatArray = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


def repulsion(
    points: FloatArray,
    targets: FloatArray,
    o: Obstacles,
    pj: NDArray[np.intp],
    *,
    improved: bool,
    cap: bool = True,
    floor: FloatArray | None = None,
    reach_cap: float | None = None,
) -> fields.Repulsion:
    """The code's pipeline for one obstacle per drone: ρ_obs → ρ_g → U_obs, F_obs."""
    pi = np.arange(len(points), dtype=np.intp)
    rho, grad = geometry.paper_distance(points, o, pi, pj, cap=cap)
    rho_g, grad_g = fields.goal_terms(points, targets)
    return fields.obstacle_repulsion(
        rho,
        grad,
        pi,
        rho_g,
        grad_g,
        k_obs=K_OBS,
        rho_0=RHO_0,
        reach_exponent=RE,
        improved=improved,
        rho_g_floor=floor,
        rho_g_cap=reach_cap,
    )


# ----------------------------------------------------------------------------------------
# Forces are −∇U (central finite differences)


def test_attraction_is_minus_gradient_of_its_potential() -> None:
    rng = np.random.default_rng(SEED)
    points = rng.uniform(-50, 50, (100, 3))
    targets = points + random_directions(rng, 100) * rng.uniform(0.01, 60.0, (100, 1))
    u, f = fields.attraction(points, targets, K_ATT)

    def u_of(x: FloatArray) -> FloatArray:
        return fields.attraction(x, targets, K_ATT)[0]

    assert_fd_close(f, -ref.fd_gradient(u_of, points, np.full(100, 1e-4)))
    rho_g = np.linalg.norm(points - targets, axis=1)
    np.testing.assert_allclose(u, 0.5 * K_ATT * rho_g**2, rtol=1e-12)


RANGES = {"near": (0.02, 0.2), "far": (0.2, RHO_0 - ref.MARGIN)}


def _samples(
    rng: np.random.Generator, cone: bool, where: str, above: bool, goal: tuple[float, float]
) -> tuple[list[ref.Obstacle], FloatArray, FloatArray, NDArray[np.intp], FloatArray]:
    """Points at paper distance in RANGES[where] from one of 8 obstacles, targets at ρ_g."""
    obs = [ref.random_obstacle(rng, cone) for _ in range(8)]
    count = 80
    rho_lo, rho_hi = RANGES[where]
    pts, scale = [], []
    for s in range(count):
        p, sc = ref.sample_paper_region(rng, obs[s % 8], rho_lo, rho_hi, above)
        pts.append(p)
        scale.append(sc)
    points = np.array(pts)
    j = (np.arange(count) % 8).astype(np.intp)
    rho_g = rng.uniform(*goal, count)
    targets = points + random_directions(rng, count) * rho_g[:, None]
    rho = np.array([ref.paper_rho(p, obs[k], cap=True)[0] for p, k in zip(pts, j, strict=True)])
    step_scale = np.minimum.reduce([np.array(scale), rho, RHO_0 - rho, rho_g, np.ones(count)])
    return obs, points, targets, j, 1e-4 * step_scale


CASES = [
    pytest.param(cone, where, above, id=f"{'cone' if cone else 'cylinder'}-{where}-"
                 f"{'above' if above else 'below'}")
    for cone in (False, True)
    for where in ("near", "far")
    for above in (False, True)
]


@pytest.mark.parametrize(("cone", "where", "above"), CASES)
def test_traditional_repulsion_is_minus_gradient(cone: bool, where: str, above: bool) -> None:
    rng = np.random.default_rng(SEED)
    obs, points, targets, j, steps = _samples(rng, cone, where, above, (1.0, 40.0))
    o = to_obstacles(obs)
    rep = repulsion(points, targets, o, j, improved=False)
    assert rep.active.all()

    def u_of(x: FloatArray) -> FloatArray:
        return repulsion(x, targets, o, j, improved=False).potential

    assert_fd_close(rep.force, -ref.fd_gradient(u_of, points, steps))


@pytest.mark.parametrize("goal", [(1.0, 40.0), (0.01, 0.2)], ids=["target-far", "target-near"])
@pytest.mark.parametrize(("cone", "where", "above"), CASES)
def test_improved_repulsion_is_minus_gradient(
    cone: bool, where: str, above: bool, goal: tuple[float, float]
) -> None:
    rng = np.random.default_rng(SEED)
    obs, points, targets, j, steps = _samples(rng, cone, where, above, goal)
    o = to_obstacles(obs)
    rep = repulsion(points, targets, o, j, improved=True)

    def u_of(x: FloatArray) -> FloatArray:
        return repulsion(x, targets, o, j, improved=True).potential

    assert_fd_close(rep.force, -ref.fd_gradient(u_of, points, steps))


@pytest.mark.parametrize("binds", [True, False], ids=["floor-binds", "floor-free"])
@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_improved_repulsion_with_reach_floor_is_minus_gradient(cone: bool, binds: bool) -> None:
    rng = np.random.default_rng(SEED)
    floor_value = RHO_0
    goal = (0.1, floor_value - 0.1) if binds else (floor_value + 0.1, 30.0)
    obs, points, targets, j, steps = _samples(rng, cone, "far", False, goal)
    floor = np.full(len(points), floor_value)
    o = to_obstacles(obs)
    rep = repulsion(points, targets, o, j, improved=True, floor=floor)

    def u_of(x: FloatArray) -> FloatArray:
        return repulsion(x, targets, o, j, improved=True, floor=floor).potential

    assert_fd_close(rep.force, -ref.fd_gradient(u_of, points, steps))
    if binds:  # the factor is the constant floor^ℜ: the force is the traditional one × it
        plain = repulsion(points, targets, o, j, improved=False)
        np.testing.assert_allclose(rep.force, plain.force * floor_value**RE, rtol=1e-12)


@pytest.mark.parametrize("binds", [True, False], ids=["cap-binds", "cap-free"])
@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_improved_repulsion_with_reach_cap_is_minus_gradient(cone: bool, binds: bool) -> None:
    rng = np.random.default_rng(SEED)
    cap_value = 5.0
    goal = (cap_value + 0.1, 40.0) if binds else (0.1, cap_value - 0.1)
    obs, points, targets, j, steps = _samples(rng, cone, "far", False, goal)
    o = to_obstacles(obs)
    rep = repulsion(points, targets, o, j, improved=True, reach_cap=cap_value)

    def u_of(x: FloatArray) -> FloatArray:
        return repulsion(x, targets, o, j, improved=True, reach_cap=cap_value).potential

    assert_fd_close(rep.force, -ref.fd_gradient(u_of, points, steps))
    if binds:  # beyond the cap the factor is 1: the traditional repulsion, exactly
        plain = repulsion(points, targets, o, j, improved=False)
        np.testing.assert_allclose(rep.force, plain.force, rtol=1e-12)
        np.testing.assert_allclose(rep.potential, plain.potential, rtol=1e-12)
    else:  # within the cap: the paper's improved repulsion over cap^ℜ, continuous at it
        paper = repulsion(points, targets, o, j, improved=True)
        np.testing.assert_allclose(rep.force, paper.force / cap_value**RE, rtol=1e-12)


def _cluster(rng: np.random.Generator, n: int) -> FloatArray:
    """Drones in a small box, no pair within 0.1 m of each other or of ρ_rep0."""
    while True:
        pts = rng.uniform(0.0, 4.0, (n, 3))
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(n, 1)]
        if d.min() > 0.1 and np.abs(d - RHO_REP0).min() > ref.MARGIN:
            return pts


@pytest.mark.parametrize("dense", [False, True], ids=["pairs", "dense"])
def test_drone_repulsion_is_minus_gradient_of_each_drones_sum(dense: bool) -> None:
    rng = np.random.default_rng(SEED)
    for _ in range(10):
        pts = _cluster(rng, 7)
        n = len(pts)

        def field(x: FloatArray) -> tuple[FloatArray, FloatArray]:
            if dense:
                u, f, _ = fields.drone_repulsion_dense(x, k_rep=K_REP, rho_rep0=RHO_REP0)
                return u, f
            i, k = geometry.drone_pairs(x, RHO_REP0)
            return fields.drone_repulsion(x, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)

        _, force = field(pts)
        assert np.any(np.linalg.norm(force, axis=1) > 0)
        for i in range(n):
            # Perturb drone i only; U_rep^i is its own sum over the others.
            def u_i(x: FloatArray, i: int = i, pts: FloatArray = pts) -> FloatArray:
                out = np.empty(len(x))
                for row in range(len(x)):
                    moved = pts.copy()
                    moved[i] = x[row]
                    out[row] = field(moved)[0][i]
                return out

            fd = -ref.fd_gradient(u_i, pts[i : i + 1], np.array([1e-5]))
            assert_fd_close(force[i : i + 1], fd)


# ----------------------------------------------------------------------------------------
# Vectorised == scalar reference


def _world(
    rng: np.random.Generator, m: int, per: int, extra: int, spread: float = 30.0
) -> tuple[list[ref.Obstacle], FloatArray, FloatArray]:
    """Mixed obstacles, drones scattered around them (some inside), random targets."""
    obs = [ref.random_obstacle(rng, cone=bool(k % 2), spread=spread) for k in range(m)]
    rows = []
    for o in obs[: max(1, m // 3)]:
        for _ in range(per):
            phi = rng.uniform(0, 2 * math.pi)
            rxy = rng.uniform(0.0, o.r * 1.5 + RHO_0)
            z = rng.uniform(o.h - 12.0, o.h + 3.0)
            rows.append((o.cx + rxy * math.cos(phi), o.cy + rxy * math.sin(phi), z))
    points = np.vstack([np.array(rows), rng.uniform(-spread, spread, (extra, 3))])
    targets = points + random_directions(rng, len(points)) * rng.uniform(
        0.05, 30.0, (len(points), 1)
    )
    return obs, points, targets


@pytest.mark.parametrize("cap", [False, True])
@pytest.mark.parametrize(
    ("improved", "with_floor"),
    [(False, False), (True, False), (True, True)],
    ids=["traditional", "improved", "improved-floor"],
)
def test_obstacle_repulsion_matches_scalar_reference(
    improved: bool, cap: bool, with_floor: bool
) -> None:
    rng = np.random.default_rng(SEED)
    obs, points, targets = _world(rng, 12, 10, 20)
    n, m = len(points), len(obs)
    o = to_obstacles(obs)
    floor = np.where(np.arange(n) % 2 == 0, RHO_0, 0.0) if with_floor else None
    pi, pj = geometry.dense_pairs(n, m)
    rho, grad = geometry.paper_distance(points, o, pi, pj, cap=cap)
    rho_g, grad_g = fields.goal_terms(points, targets)
    rep = fields.obstacle_repulsion(
        rho, grad, pi, rho_g, grad_g, k_obs=K_OBS, rho_0=RHO_0, reach_exponent=RE,
        improved=improved, rho_g_floor=floor,
    )  # fmt: skip
    assert np.all(np.isfinite(rep.force)) and np.all(np.isfinite(rep.potential))
    clean = np.ones(n, dtype=bool)  # drones with no pair inside an obstacle
    n_active = 0
    for p in range(len(pi)):
        i, j = int(pi[p]), int(pj[p])
        x, g, ob = points[i], targets[i], obs[j]
        r, _ = ref.paper_rho(x, ob, cap)
        if r <= 0:
            clean[i] = False
            continue
        n_active += bool(rep.active[p])
        assert bool(rep.active[p]) == (r <= RHO_0)
        fl = None if floor is None else float(floor[i])
        if improved:
            rg, _ = ref.goal_distance(x, g)
            want_u = ref.u_obs_improved(r, rg, K_OBS, RHO_0, RE, ref.Reach(fl))
            want_f = ref.f_obs_improved(x, g, ob, K_OBS, RHO_0, RE, cap, ref.Reach(fl))
        else:
            want_u = ref.u_obs_traditional(r, K_OBS, RHO_0)
            want_f = ref.f_obs_traditional(r, ref.paper_rho(x, ob, cap)[1], K_OBS, RHO_0)
        assert rep.potential[p] == pytest.approx(want_u, rel=1e-10, abs=1e-12)
        np.testing.assert_allclose(rep.force[p], want_f, rtol=1e-10, atol=1e-12)
    assert n_active > 20 and not clean.all()
    # Per-drone sums: the kernel's agree with the pairs' and with the reference.
    dense = rep.drone_force
    generic = np.zeros((n, 3))
    np.add.at(generic, pi, rep.force)
    np.testing.assert_allclose(dense, generic, rtol=1e-12, atol=1e-12)
    for i in np.flatnonzero(clean).tolist():
        want = np.zeros(3)
        for ob in obs:
            if improved:
                reach = ref.Reach(None if floor is None else float(floor[i]))
                want += ref.f_obs_improved(points[i], targets[i], ob, K_OBS, RHO_0, RE, cap, reach)
            else:
                r, gr = ref.paper_rho(points[i], ob, cap)
                want += ref.f_obs_traditional(r, gr, K_OBS, RHO_0)
        np.testing.assert_allclose(dense[i], want, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("cap", [False, True])
def test_pruned_pairs_give_the_dense_sums(cap: bool) -> None:
    """With > DENSE_MAX_OBSTACLES the k-d tree pairs give the same per-drone U and F."""
    rng = np.random.default_rng(SEED)
    m = geometry.DENSE_MAX_OBSTACLES + 22
    obs, points, targets = _world(rng, m, 4, 60, spread=40.0)
    n = len(points)
    o = to_obstacles(obs)
    index = PairIndex(o)
    assert not index.dense
    rho_g, grad_g = fields.goal_terms(points, targets)

    def sums(pi: NDArray[np.intp], pj: NDArray[np.intp]) -> FloatArray:
        rho, grad = geometry.paper_distance(points, o, pi, pj, cap=cap)
        rep = fields.obstacle_repulsion(
            rho, grad, pi, rho_g, grad_g, k_obs=K_OBS, rho_0=RHO_0, reach_exponent=RE,
            improved=True,
        )  # fmt: skip
        return np.column_stack([rep.drone_potential, rep.drone_force, rep.drone_active])

    pi, pj = index.pairs(points, RHO_0)
    assert len(pi) < n * m
    pruned = sums(pi, pj)
    di, dj = geometry.dense_pairs(n, m)
    dense = sums(di, dj)
    assert dense[:, 4].sum() > 10  # many active pairs
    np.testing.assert_allclose(pruned, dense, rtol=1e-12, atol=1e-12)


def test_drone_repulsion_matches_scalar_reference() -> None:
    rng = np.random.default_rng(SEED)
    for n in (2, 9, 80):  # 80 > 64: drone_pairs takes its k-d tree path
        pts = rng.uniform(0.0, 1.3 * n ** (1 / 3), (n, 3))
        i, k = geometry.drone_pairs(pts, RHO_REP0)
        u, f = fields.drone_repulsion(pts, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)
        ud, fd, dist = fields.drone_repulsion_dense(pts, k_rep=K_REP, rho_rep0=RHO_REP0)
        plist = pts.tolist()
        want_u = [ref.u_rep(plist, a, K_REP, RHO_REP0) for a in range(n)]
        want_f = [ref.f_rep(plist, a, K_REP, RHO_REP0) for a in range(n)]
        np.testing.assert_allclose(u, want_u, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(f, want_f, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ud, want_u, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(fd, want_f, rtol=1e-10, atol=1e-10)
        assert np.all(np.diag(dist) == np.inf)
        assert np.count_nonzero(u) > 0


def test_goal_terms_match_reference() -> None:
    rng = np.random.default_rng(SEED)
    points = rng.uniform(-10, 10, (50, 3))
    targets = rng.uniform(-10, 10, (50, 3))
    rho_g, grad = fields.goal_terms(points, targets)
    for a in range(50):
        r, g = ref.goal_distance(points[a], targets[a])
        assert rho_g[a] == pytest.approx(r, rel=1e-14)
        np.testing.assert_allclose(grad[a], g, rtol=1e-12)
        np.testing.assert_allclose(
            fields.attraction(points[a : a + 1], targets[a : a + 1], K_ATT)[1][0],
            ref.f_att(points[a], targets[a], K_ATT),
            rtol=1e-14,
        )


# ----------------------------------------------------------------------------------------
# Zero and coincident cases


def _single(
    ob: ref.Obstacle, point: tuple[float, float, float], target: tuple[float, float, float],
    *, improved: bool, cap: bool = False,
) -> fields.Repulsion:
    return repulsion(
        np.array([point]), np.array([target]), to_obstacles([ob]), np.zeros(1, dtype=np.intp),
        improved=improved, cap=cap,
    )  # fmt: skip


def test_drone_exactly_at_its_target() -> None:
    point = (4.0, 0.0, 2.0)
    u, f = fields.attraction(np.array([point]), np.array([point]), K_ATT)
    assert u[0] == 0.0
    np.testing.assert_array_equal(f, 0.0)
    rho_g, grad = fields.goal_terms(np.array([point]), np.array([point]))
    assert rho_g[0] == 0.0
    np.testing.assert_array_equal(grad, 0.0)
    # An obstacle 1 m away: the improved repulsion vanishes with ρ_g^ℜ (finite, ≈ 0)…
    ob = ref.Obstacle(0.0, 0.0, 3.0, 10.0, cone=False)
    rep = _single(ob, point, point, improved=True)
    assert rep.active[0]
    assert np.all(np.isfinite(rep.force))
    plain = _single(ob, point, point, improved=False)
    scale = float(np.linalg.norm(plain.force))
    assert scale > 1.0
    assert float(np.linalg.norm(rep.force)) < 1e-5 * scale
    assert rep.potential[0] < 1e-5 * plain.potential[0]
    # … and approaches it continuously: the force at ρ_g = 1e-6 is ≈ the reference's.
    near = (point[0] + 1e-6, point[1], point[2])
    rep_near = _single(ob, near, point, improved=True)
    want = ref.f_obs_improved(near, point, ob, K_OBS, RHO_0, RE)
    np.testing.assert_allclose(rep_near.force[0], want, rtol=1e-8)


def test_improved_repulsion_is_exactly_zero_at_the_target() -> None:
    point = (4.0, 0.0, 2.0)
    rep = _single(ref.Obstacle(0.0, 0.0, 3.0, 10.0, cone=False), point, point, improved=True)
    assert rep.potential[0] == 0.0  # ½ K (1/ρ − 1/ρ_0)² · 0^ℜ
    np.testing.assert_array_equal(rep.force, 0.0)


def test_two_coincident_drones_give_finite_zero_pair_force() -> None:
    pts = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [2.0, 2.0, 3.0]])
    i, k = geometry.drone_pairs(pts, RHO_REP0)
    u, f = fields.drone_repulsion(pts, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)
    ud, fd, _ = fields.drone_repulsion_dense(pts, k_rep=K_REP, rho_rep0=RHO_REP0)
    for uu, ff in ((u, f), (ud, fd)):
        assert np.all(np.isfinite(uu)) and np.all(np.isfinite(ff))
        # The coincident pair adds nothing; only the third drone pushes (along −x on 0, 1).
        third = ref.f_rep(pts[[0, 2]].tolist(), 0, K_REP, RHO_REP0)
        np.testing.assert_allclose(ff[0], third, rtol=1e-12)
        np.testing.assert_allclose(ff[1], third, rtol=1e-12)
        np.testing.assert_allclose(ff[2], -2 * np.array(third), rtol=1e-12)
    only_two = pts[:2]
    i, k = geometry.drone_pairs(only_two, RHO_REP0)
    _, f2 = fields.drone_repulsion(only_two, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)
    np.testing.assert_array_equal(f2, 0.0)


def test_no_obstacles_and_empty_fleet() -> None:
    points = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    targets = points + 1.0
    pi, pj = geometry.dense_pairs(2, 0)
    rho, grad = geometry.paper_distance(points, Obstacles.empty(), pi, pj)
    rho_g, grad_g = fields.goal_terms(points, targets)
    for improved in (False, True):
        rep = fields.obstacle_repulsion(
            rho, grad, pi, rho_g, grad_g, k_obs=K_OBS, rho_0=RHO_0, reach_exponent=RE,
            improved=improved,
        )  # fmt: skip
        assert rep.force.shape == (0, 3) and rep.potential.shape == (0,)
        np.testing.assert_array_equal(rep.drone_force, 0.0)
    none = np.zeros((0, 3))
    u, f = fields.attraction(none, none, K_ATT)
    assert u.shape == (0,) and f.shape == (0, 3)
    i, k = geometry.drone_pairs(none, RHO_REP0)
    u, f = fields.drone_repulsion(none, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)
    assert u.shape == (0,) and f.shape == (0, 3)
    ud, fd, dist = fields.drone_repulsion_dense(none, k_rep=K_REP, rho_rep0=RHO_REP0)
    assert ud.shape == (0,) and fd.shape == (0, 3) and dist.shape == (0, 0)
    one = np.zeros((1, 3))
    i, k = geometry.drone_pairs(one, RHO_REP0)
    np.testing.assert_array_equal(
        fields.drone_repulsion(one, i, k, k_rep=K_REP, rho_rep0=RHO_REP0)[1], 0.0
    )


@pytest.mark.parametrize("improved", [False, True], ids=["traditional", "improved"])
@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_influence_boundary(cone: bool, improved: bool) -> None:
    """Just outside ρ_0: nothing. Just inside: a small push away. At ρ_0: continuous (0)."""
    ob = ref.Obstacle(0.0, 0.0, 2.0, 20.0, cone)
    z = 5.0
    target = (40.0, 0.0, 5.0)
    for gap, active in ((RHO_0 + 1e-6, False), (RHO_0 - 1e-3, True), (RHO_0, True)):
        x = (gap + ob.radius_at(z), 0.0, z)
        rep = _single(ob, x, target, improved=improved)
        assert bool(rep.active[0]) == active
        if gap > RHO_0:
            assert rep.potential[0] == 0.0
            np.testing.assert_array_equal(rep.force, 0.0)
        elif gap == RHO_0:
            assert rep.potential[0] == pytest.approx(0.0, abs=1e-15)
            np.testing.assert_allclose(rep.force, 0.0, atol=1e-12)
        else:
            assert rep.potential[0] > 0
            assert rep.force[0, 0] > 0  # away from the axis (the target is further out too)
    # Above the top: the paper's ρ is ∞, so no repulsion at all without the cap.
    rep = _single(ob, (ob.r + 0.5, 0.0, ob.h + 0.5), target, improved=improved)
    assert not rep.active[0] and rep.potential[0] == 0.0
    np.testing.assert_array_equal(rep.force, 0.0)


@pytest.mark.parametrize("improved", [False, True], ids=["traditional", "improved"])
@pytest.mark.parametrize("cone", [False, True], ids=["cylinder", "cone"])
def test_inside_an_obstacle_gives_a_finite_force_pointing_out(cone: bool, improved: bool) -> None:
    rng = np.random.default_rng(SEED)
    obs = [ref.random_obstacle(rng, cone) for _ in range(6)]
    o = to_obstacles(obs)
    region = "inside" if cone else "inside_side"
    pts = np.array([ref.sample_clearance_region(rng, obs[s % 6], region)[0] for s in range(30)])
    j = (np.arange(30) % 6).astype(np.intp)
    targets = pts + random_directions(rng, 30) * 10.0
    rep = repulsion(pts, targets, o, j, improved=improved)
    assert rep.active.all()
    assert np.all(np.isfinite(rep.force)) and np.all(np.isfinite(rep.potential))
    _, outward = geometry.clearance(pts, o, np.arange(30, dtype=np.intp), j)
    along = np.einsum("ij,ij->i", rep.force, outward)
    assert np.all(along > 0)
    # Pointing out: within a few degrees of the outward normal of the paper's ρ.
    _, grad = geometry.paper_distance(pts, o, np.arange(30, dtype=np.intp), j)
    cos = np.einsum("ij,ij->i", rep.force, grad) / (
        np.linalg.norm(rep.force, axis=1) * np.linalg.norm(grad, axis=1)
    )
    assert np.all(cos > 0.999)


def test_drone_on_an_obstacle_axis_gets_a_finite_force() -> None:
    for cone in (False, True):
        ob = ref.Obstacle(1.0, 1.0, 2.0, 10.0, cone)
        for improved in (False, True):
            rep = _single(ob, (1.0, 1.0, 4.0), (20.0, 0.0, 4.0), improved=improved, cap=True)
            assert np.all(np.isfinite(rep.force)) and np.isfinite(rep.potential[0])
            if cone:  # the cone's ρ still rises upwards: it pushes the drone up and out
                assert rep.force[0, 2] > 0
