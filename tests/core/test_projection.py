"""``project_halfspaces``: the least change into half-spaces, swept vector by vector."""

from __future__ import annotations

import numpy as np
import pytest

from apf_mav.core.projection import project_halfspaces


def sequential(
    v: np.ndarray, rows: np.ndarray, normals: np.ndarray, least: np.ndarray, passes: int
) -> np.ndarray:
    """The rule as written down: sweeps over every constraint in order, each met against
    the vector as the earlier ones left it, until a sweep changes nothing."""
    out: np.ndarray = v.astype(float).copy()
    for _ in range(passes):
        changed = False
        for r in range(len(rows)):
            i = rows[r]
            dot = float(out[i] @ normals[r])
            if dot < least[r] - 1e-9:
                out[i] += (least[r] - dot) * normals[r]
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
