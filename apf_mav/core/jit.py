"""Compiled kernels: the loops that numpy can only run as many small array calls.

A kernel is written once, as plain Python over arrays, and compiled by numba with its one
signature when its module is imported (:func:`kernel`). The compiled code is cached on disk
(numba's ``cache=True``: ``NUMBA_CACHE_DIR`` if set, ``__pycache__`` beside the source, numba's
user cache where that is not writable, and last a private directory of the user's under
the temporary directory, :func:`private_cache_dir`; compiled in memory, with a warning,
where none is), so only the first import on a machine pays the compile; a process that
imports the package before it starts workers (``evaluate``, ``sweep``) has compiled them
for its workers too, which then load the cache instead of racing to write it.

A kernel the planner's step calls from Python writes its arrays into arrays it is given
and returns scalars only: numba makes a new Python object of every array a kernel returns,
~0.7 µs each here, against ~0.1 µs to allocate one with numpy and pass it in, and at
6 drones × 6 obstacles a step's maths costs less than a few of those. Kernels called from
kernels return arrays freely. A kernel copies an array into another with :func:`put_rows`,
:func:`put_values` or :func:`put_flags` and fills one with ``fill``, not with a slice
assignment (``out[:] = a``), which numba takes 0.7–5 s to compile, against ~0.15 s.

The kernels keep the GIL (no ``nogil``): the control loop's thread gives it up only where it
waits, not to MAVSDK's callback threads in the middle of a tick.

A kernel reads numpy, math and the names of the package's kernel modules
(:data:`KERNEL_MODULES`) only, so it may call another module's kernel or read its
constants: a compiled kernel holds a copy of every kernel it calls, so its cache is stamped
with the sources of every kernel module, not only its own file as numba's own stamp would
be, and editing any of them recompiles them all (``tests/core/test_jit.py`` checks both).

``NUMBA_DISABLE_JIT=1`` runs every kernel as the Python it is written in (for a debugger).
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import warnings
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba.core import caching, typeinfer

__all__ = [
    "KERNEL_MODULES",
    "as_kernel_array",
    "kernel",
    "kernel_sources_stamp",
    "put_flags",
    "put_rows",
    "put_values",
]

F = TypeVar("F", bound=Callable[..., Any])

#: Every module of the package that compiles kernels (a kernel may read these only).
KERNEL_MODULES = (
    "apf_mav.control.barrier",
    "apf_mav.core.fields",
    "apf_mav.core.formation",
    "apf_mav.core.geometry",
    "apf_mav.core.jit",
    "apf_mav.core.minima",
    "apf_mav.core.projection",
    "apf_mav.planner.escapes",
    "apf_mav.planner.guards",
    "apf_mav.planner.slots",
    "apf_mav.planner.step",
)

_PACKAGE = Path(__file__).resolve().parent.parent


def _module_path(module: str) -> Path:
    return _PACKAGE.parent.joinpath(*module.split(".")).with_suffix(".py")


def sources_stamp(paths: tuple[Path, ...]) -> bytes:
    """The SHA-256 of the files' names and contents, in order."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.digest()


@cache
def kernel_sources_stamp() -> bytes:
    """Every kernel's cache stamp: the sources of all :data:`KERNEL_MODULES`, read once
    per process (numba's own stamp is the kernel's file alone)."""
    return sources_stamp(tuple(_module_path(m) for m in KERNEL_MODULES))


class _PackageStamp:
    def get_source_stamp(self) -> bytes:
        return kernel_sources_stamp()


# numba's locators, in numba's order (NUMBA_CACHE_DIR, __pycache__, the user cache), with
# the package-wide stamp.
class _UserProvided(_PackageStamp, caching.UserProvidedCacheLocator):
    pass


class _InTree(_PackageStamp, caching.InTreeCacheLocator):
    pass


class _UserWide(_PackageStamp, caching.UserWideCacheLocator):
    pass


def private_cache_dir() -> Path | None:
    """The last resort for the cache: a directory of this user's own under the system's
    temporary directory, made private (0700) if new; ``None`` if it cannot be, or if it
    exists and is not this user's alone (a cache holds pickles, loaded as code)."""
    path = Path(tempfile.gettempdir()) / f"apf_mav-numba-{os.getuid()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
    except OSError:
        return None
    private = stat.S_ISDIR(st.st_mode) and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    return path if private and st.st_uid == os.getuid() else None


class _Private(_PackageStamp, caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """:func:`private_cache_dir`, where no other locator has a writable directory (no
    NUMBA_CACHE_DIR, a read-only install, a HOME that cannot be written)."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        subpath = self.get_suitable_cache_subpath(py_file)  # type: ignore[no-untyped-call]
        self._cache_path = os.path.join(str(private_cache_dir()), subpath)

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        if private_cache_dir() is None:
            return None
        return super().from_function(py_func, py_file)  # type: ignore[no-untyped-call]


class _CacheImpl(caching.CompileResultCacheImpl):
    # numba's name.
    _locator_classes = [_UserProvided, _InTree, _UserWide, _Private]  # noqa: RUF012


class _Cache(caching.FunctionCache):
    _impl_class = _CacheImpl


def _jit_disabled() -> bool:
    """``NUMBA_DISABLE_JIT``: njit returns the function itself."""
    return bool(getattr(numba.config, "DISABLE_JIT", False))


def kernel(signature: str) -> Callable[[F], F]:
    """Compile the decorated function now, for ``signature`` only (numba's notation, e.g.
    ``"float64[:, ::1](float64[:, ::1], intp[::1])"``), and cache the result on disk under
    the package-wide stamp (:func:`kernel_sources_stamp`)."""

    def wrap(fn: F) -> F:
        disp = numba.njit(nogil=False, boundscheck=False)(fn)
        if _jit_disabled():
            return cast(F, disp)
        # What njit(signature, cache=True) does, with this package's cache; compiled in
        # memory (every process pays the compile) where no directory can hold it.
        try:
            disp._cache = _Cache(fn)  # type: ignore[attr-defined, no-untyped-call]
        except RuntimeError:  # numba's "no locator available"
            _warn_uncached()
        with typeinfer.register_dispatcher(disp):
            disp.compile(signature)
        disp.disable_compile()
        return cast(F, disp)

    return wrap


@cache
def _warn_uncached() -> None:
    """Once per process: the kernels compile on every start."""
    warnings.warn(
        "apf_mav: no writable directory for the compiled kernels' cache, so they compile"
        " on every start: set NUMBA_CACHE_DIR to a writable directory",
        RuntimeWarning,
        stacklevel=3,
    )


def as_kernel_array(a: Any, dtype: type = np.float64) -> np.ndarray:
    """``a`` as a kernel's signature takes it: a writeable C-contiguous array of ``dtype``
    (``a`` itself where it already is one; a copy of a read-only view, e.g. a broadcast)."""
    out: np.ndarray = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()


@kernel("void(float64[:, ::1], float64[:, ::1])")
def put_rows(out: np.ndarray, a: np.ndarray) -> None:
    """``out[:] = a`` for two (n, k) arrays of one shape, element by element."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = a[i, j]


@kernel("void(float64[::1], float64[::1])")
def put_values(out: np.ndarray, a: np.ndarray) -> None:
    """``out[:] = a`` for two (n,) arrays of one length."""
    for i in range(len(out)):
        out[i] = a[i]


@kernel("void(boolean[::1], boolean[::1])")
def put_flags(out: np.ndarray, a: np.ndarray) -> None:
    """``out[:] = a`` for two (n,) boolean arrays of one length."""
    for i in range(len(out)):
        out[i] = a[i]
