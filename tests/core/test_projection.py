"""``project_halfspaces``: the least change into half-spaces, swept vector by vector."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.core.projection import project_halfspaces


def sequential(
    v: np.ndarray,
    rows: np.ndarray,
    normals: np.ndarray,
    least: np.ndarray,
    passes: int,
    others: np.ndarray | None = None,
) -> np.ndarray:
    """The rule as written down: sweeps over every constraint in order, each met against
    the vectors as the earlier ones left them, until a sweep changes nothing; one on a
    difference (``others[r]`` ≥ 0) moves each of its two vectors half the way."""
    out: np.ndarray = v.astype(float).copy()
    other = np.full(len(rows), -1) if others is None else others
    for _ in range(passes):
        changed = False
        for r in range(len(rows)):
            i, o = rows[r], other[r]
            dot = float((out[i] - (out[o] if o >= 0 else 0.0)) @ normals[r])
            if dot < least[r] - 1e-9:
                if o < 0:
                    out[i] += (least[r] - dot) * normals[r]
                else:
                    out[i] += 0.5 * (least[r] - dot) * normals[r]
                    out[o] -= 0.5 * (least[r] - dot) * normals[r]
                changed = True
        if not changed:
            break
    return out


def unit(rng: np.random.Generator, c: int) -> np.ndarray:
    n = rng.normal(size=(c, 3))
    out: np.ndarray = n / np.linalg.norm(n, axis=1)[:, None]
    return out


@pytest.mark.parametrize("seed", range(5))
def test_the_compiled_sweep_is_the_sequential_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(40):
        n, c = int(rng.integers(1, 40)), int(rng.integers(0, 300))
        v = rng.normal(size=(n, 3))
        rows = rng.integers(0, n, c)
        normals, least = unit(rng, c), rng.normal(size=c)
        got = project_halfspaces(v, rows, normals, least, passes=4, tolerance=1e-9)
        np.testing.assert_allclose(got, sequential(v, rows, normals, least, 4), atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_constraints_on_pairs_are_swept_as_written_down(seed: int) -> None:
    """Constraints on one vector and on the difference of two, mixed in any order: the
    compiled sweep (which skips the vectors it can) is the sequential one."""
    rng = np.random.default_rng(100 + seed)
    for _ in range(40):
        n, c = int(rng.integers(2, 30)), int(rng.integers(0, 200))
        v = rng.normal(size=(n, 3))
        rows = rng.integers(0, n, c)
        others = np.where(rng.random(c) < 0.5, (rows + rng.integers(1, n, c)) % n, -1)
        normals, least = unit(rng, c), rng.normal(size=c)
        got = project_halfspaces(v, rows, normals, least, passes=6, tolerance=1e-9,
                                 others=others)  # fmt: skip
        want = sequential(v, rows, normals, least, 6, others)
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_a_pair_is_met_by_the_least_change_to_both() -> None:
    """Two vectors closing at 4 along x, asked to close at no more than 1: each gives up
    half of the 3, the third vector is left alone."""
    v = np.array([[2.0, 1.0, 0.0], [-2.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    normal = np.array([[-1.0, 0.0, 0.0]])  # (v0 − v1)·(−x) ≥ −1
    got = project_halfspaces(v, np.array([0]), normal, np.array([-1.0]), passes=4,
                             tolerance=0, others=np.array([1]))  # fmt: skip
    np.testing.assert_allclose(got, [[0.5, 1.0, 0.0], [-0.5, 0.0, 0.0], [5.0, 5.0, 5.0]])


def test_the_inputs_are_taken_as_they_come() -> None:
    """Rows of any integer type, normals sliced out of a bigger array (not contiguous),
    float32 bounds: the same result as from clean float64 and intp arrays; ``v`` itself
    is left alone."""
    rng = np.random.default_rng(7)
    v = rng.normal(size=(6, 3))
    rows = rng.integers(0, 6, 30)
    wide = unit(rng, 60)
    least = rng.normal(size=30)
    want = sequential(v, rows, wide[::2], least.astype(np.float32).astype(float), 4)
    before = v.copy()
    got = project_halfspaces(v, rows.astype(np.int32), wide[::2], least.astype(np.float32),
                             passes=4, tolerance=1e-9)  # fmt: skip
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_array_equal(v, before)


def test_one_violated_constraint_is_met_by_the_least_change() -> None:
    v = np.array([[2.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    normal = np.array([[-1.0, 0.0, 0.0]])  # no faster than 0.5 m/s along +x
    got = project_halfspaces(v, np.array([0]), normal, np.array([-0.5]), passes=4, tolerance=0)
    np.testing.assert_allclose(got, [[0.5, 0.0, 0.0], [1.0, 1.0, 0.0]])


def test_a_crevice_is_met_after_several_sweeps() -> None:
    """Two half-spaces whose normals are 120° apart (a 60° wedge): meeting the second
    breaks the first, so one sweep is not enough; more sweeps meet both."""
    a = np.array([1.0, 0.0, 0.0])
    b = np.array([np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3), 0.0])
    v = np.array([[-2.0, -2.0, 0.0]])
    rows, normals, least = np.array([0, 0]), np.vstack([a, b]), np.array([0.0, 0.0])
    one = project_halfspaces(v, rows, normals, least, passes=1, tolerance=1e-9)
    many = project_halfspaces(v, rows, normals, least, passes=50, tolerance=1e-9)
    assert (normals @ one[0]).min() < -1e-6, "one sweep is not enough here"
    assert (normals @ many[0]).min() >= -1e-6


def test_a_constraint_met_at_first_is_swept_when_its_vector_moves_that_far() -> None:
    """A point 1 below the apex of a narrow wedge (y ≥ |x| cot 0.05) falls short of each
    side by only 0.05, yet fifty sweeps carry it 0.4 up toward the apex, across a third
    half-space (y ≤ −0.75) whose slack, 0.25, was five times that at the start: it must
    be swept all the same."""
    phi = 0.05
    v = np.array([[0.0, -1.0, 0.0]])
    normals = np.array([[np.cos(phi), np.sin(phi), 0.0], [-np.cos(phi), np.sin(phi), 0.0],
                        [0.0, -1.0, 0.0]])  # fmt: skip
    rows, least = np.array([0, 0, 0]), np.array([0.0, 0.0, 0.75])
    got = project_halfspaces(v, rows, normals, least, passes=50, tolerance=1e-9)
    want = sequential(v, rows, normals, least, 50)
    assert want[0, 1] == pytest.approx(-0.75)  # the third one binds in the end
    np.testing.assert_allclose(got, want, atol=1e-12)
