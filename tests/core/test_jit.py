"""The compiled kernels: what they take, and that compiled they compute what their Python
computes (``NUMBA_DISABLE_JIT=1`` runs each as the Python it is written in)."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

from apf_mav.core.jit import as_kernel_array
from tests.support.paths import ROOT

#: Every module that compiles kernels.
KERNEL_MODULES = sorted(
    ".".join(path.relative_to(ROOT).with_suffix("").parts)
    for path in (ROOT / "apf_mav").rglob("*.py")
    if "@kernel(" in path.read_text(encoding="utf-8")
)

#: A flight long enough to pass the paper formation's first obstacles: narrowing, escapes
#: and the collision guard all act in it.
STEPS = 300

_PLAN = f"""
import json, sys
import numpy as np
from apf_mav.mission import Mission
from apf_mav.sim.simulate import simulate
r = simulate(Mission.from_yaml(sys.argv[1]), max_steps={STEPS})
json.dump({{"positions": np.asarray(r.positions).tolist(), "steps": r.steps}}, sys.stdout)
"""


def _plan(jit: bool) -> dict[str, object]:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "0" if jit else "1"}
    out = subprocess.run(
        [sys.executable, "-c", _PLAN, str(ROOT / "missions" / "paper_formation.yaml")],
        env=env, check=True, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_compiled_kernels_plan_what_their_python_plans() -> None:
    compiled, python = _plan(jit=True), _plan(jit=False)
    assert compiled["steps"] == python["steps"] == STEPS
    np.testing.assert_allclose(
        np.asarray(compiled["positions"]), np.asarray(python["positions"]), rtol=0, atol=1e-9
    )


def test_kernel_arrays_are_writeable_and_c_contiguous() -> None:
    a = np.zeros((4, 3))
    assert as_kernel_array(a) is a  # no copy of what already fits
    view = np.broadcast_to(np.arange(3.0), (4, 3))  # read-only
    got = as_kernel_array(view)
    assert got.flags.writeable and got.flags.c_contiguous
    np.testing.assert_array_equal(got, view)
    strided = np.zeros((3, 4)).T
    assert as_kernel_array(strided).flags.c_contiguous
    assert as_kernel_array([1, 2], np.intp).dtype == np.intp


def _imported_from_the_package(source: str) -> set[str]:
    """The names a module binds by importing from apf_mav (modules and their names)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("apf_mav"):
            names |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {a.asname or a.name.split(".")[0] for a in node.names
                      if a.name.startswith("apf_mav")}  # fmt: skip
    return names


@pytest.mark.parametrize("module", KERNEL_MODULES)
def test_a_kernel_reads_only_its_own_modules_globals(module: str) -> None:
    """numba's cache checks only the kernel's own file: a kernel that calls or reads
    another module's function or constant would keep its stale compiled copy after that
    module changes. So a kernel reads numpy, math and its own module's names only."""
    mod = importlib.import_module(module)
    foreign = _imported_from_the_package(inspect.getsource(mod))
    kernels = [k for k in vars(mod).values()
               if isinstance(k, CPUDispatcher) and k.py_func.__module__ == module]  # fmt: skip
    assert kernels, f"{module} compiles no kernel of its own"
    for k in kernels:
        used = set(inspect.getclosurevars(k.py_func).globals)
        assert not used & foreign, f"{module}.{k.py_func.__name__} reads {sorted(used & foreign)}"


def test_read_only_obstacle_arrays_are_taken() -> None:
    from apf_mav.core import geometry

    height = np.array([5.0, 6.0])
    height.setflags(write=False)
    obs = geometry.Obstacles.from_arrays([[0.0, 0.0], [9.0, 0.0]], [1.0, 1.0], height,
                                         [False, True])  # fmt: skip
    pi, pj = geometry.dense_pairs(1, 2)
    rho, _ = geometry.paper_distance(np.array([[3.0, 0.0, 1.0]]), obs, pi, pj)
    assert rho[0] == pytest.approx(2.0)


def test_bad_indexes_raise_instead_of_reading_past_an_array() -> None:
    """The kernels run without bounds checks: their callers' indexes are checked."""
    from apf_mav.core import fields, formation

    X = np.zeros((3, 3))
    with pytest.raises(IndexError):
        formation.targets(X, np.zeros(3), np.zeros((3, 3)), np.array([0, 0, 7]))
    with pytest.raises(ValueError, match="offsets"):
        formation.targets(X, np.zeros(3), np.zeros((1, 3)), 0)
    with pytest.raises(IndexError):
        fields.obstacle_repulsion(
            np.array([1.0]), np.zeros((1, 3)), np.array([5]), np.ones(3), np.zeros((3, 3)),
            k_obs=1.0, rho_0=3.0, reach_exponent=2.0, improved=True,
        )  # fmt: skip
