"""The compiled kernels: what they take, and that compiled they compute what their Python
computes (``NUMBA_DISABLE_JIT=1`` runs each as the Python it is written in)."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

from apf_mav.core import jit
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


def _imported_from_the_package(source: str) -> dict[str, str]:
    """The names a module binds by importing from apf_mav, each with the module it is (a
    module imported from a package) or was imported from."""
    names: dict[str, str] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("apf_mav"):
            origin = node.module or ""
            for a in node.names:
                whole = f"{origin}.{a.name}"
                names[a.asname or a.name] = whole if _is_module(whole) else origin
        elif isinstance(node, ast.Import):
            names |= {a.asname or a.name.split(".")[0]: a.name for a in node.names
                      if a.name.startswith("apf_mav")}  # fmt: skip
    return names


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # name's parent is a module, not a package
        return False


def test_every_kernel_module_is_listed() -> None:
    assert list(KERNEL_MODULES) == sorted(jit.KERNEL_MODULES)


@pytest.mark.parametrize("module", KERNEL_MODULES)
def test_a_kernel_reads_only_kernel_modules(module: str) -> None:
    """A kernel may read another module's kernel or constant only where that module's
    source is part of every kernel's cache stamp: else its compiled copy would go stale."""
    mod = importlib.import_module(module)
    foreign = _imported_from_the_package(inspect.getsource(mod))
    kernels = [k for k in vars(mod).values()
               if isinstance(k, CPUDispatcher) and k.py_func.__module__ == module]  # fmt: skip
    assert kernels, f"{module} compiles no kernel of its own"
    for k in kernels:
        used = set(inspect.getclosurevars(k.py_func).globals) & set(foreign)
        outside = {name: foreign[name] for name in used
                   if foreign[name] not in jit.KERNEL_MODULES}  # fmt: skip
        assert not outside, f"{module}.{k.py_func.__name__} reads {outside}"


@pytest.mark.skipif(jit._jit_disabled(), reason="NUMBA_DISABLE_JIT: nothing cached")
@pytest.mark.parametrize("module", KERNEL_MODULES)
def test_every_kernel_is_cached_under_the_stamp_of_all_kernel_modules(module: str) -> None:
    mod = importlib.import_module(module)
    stamp = jit.sources_stamp(tuple(ROOT.joinpath(*m.split(".")).with_suffix(".py")
                                    for m in jit.KERNEL_MODULES))  # fmt: skip
    for k in vars(mod).values():
        if isinstance(k, CPUDispatcher) and k.py_func.__module__ == module:
            locator = k._cache._impl.locator  # type: ignore[attr-defined]
            assert locator.get_source_stamp() == stamp, k.py_func.__name__


def test_the_stamp_changes_with_any_of_its_sources(tmp_path: Path) -> None:
    paths = tuple(tmp_path / f"{name}.py" for name in ("a", "b", "c"))
    for p in paths:
        p.write_text("x = 1\n")
    before = jit.sources_stamp(paths)
    assert jit.sources_stamp(paths) == before
    for p in paths:
        p.write_text("x = 2\n")
        assert jit.sources_stamp(paths) != before, p.name
        p.write_text("x = 1\n")
    assert jit.sources_stamp(paths[::-1]) != before  # the order is part of it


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


_NO_HOME_KERNEL = """
import sys, warnings
sys.path.insert(0, sys.argv[1])
warnings.simplefilter("always")
import kern
print(type(kern.double._cache).__name__, kern.double(2.0))
impl = getattr(kern.double._cache, "_impl", None)
print(type(impl.locator).__name__ if impl is not None else "-")
"""


@pytest.mark.parametrize("shared_tmp", [False, True])
def test_without_a_writable_cache_directory_kernels_still_compile(
    tmp_path: Path, shared_tmp: bool
) -> None:
    """No NUMBA_CACHE_DIR, no writable ``__pycache__`` beside the source (a file there) and
    a HOME that cannot hold a cache: the kernels are cached in a private directory under
    the temporary directory, or, where that directory is not this user's alone, compiled
    in memory with a warning; never numba's "no locator available" at import."""
    source = tmp_path / "src"
    source.mkdir()
    (source / "kern.py").write_text(
        "from apf_mav.core.jit import kernel\n\n\n"
        '@kernel("float64(float64)")\n'
        "def double(x):\n"
        "    return 2.0 * x\n",
        encoding="utf-8",
    )
    (source / "__pycache__").write_text("not a directory", encoding="utf-8")
    temp = tmp_path / "tmp"
    temp.mkdir()
    if shared_tmp:  # another user's, or anybody's: not to be loaded from
        private = temp / f"apf_mav-numba-{os.getuid()}"
        private.mkdir()
        private.chmod(0o777)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(HOME="/dev/null", XDG_CACHE_HOME="/dev/null", TMPDIR=str(temp))
    env["PYTHONPATH"] = str(ROOT)
    out = subprocess.run(
        [sys.executable, "-c", _NO_HOME_KERNEL, str(source)],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[1] == "4.0"
    if shared_tmp:
        assert lines[0] == "NullCache" and "compile on every start" in out.stderr
    else:
        assert lines[0] == "_Cache" and lines[2] == "_Private"
        assert any((temp / f"apf_mav-numba-{os.getuid()}").rglob("*.nbi"))
