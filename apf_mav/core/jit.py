"""Compiled kernels: the loops that numpy can only run as many small array calls.

A kernel is written once, as plain Python over arrays, and compiled by numba with its one
signature when its module is imported (:func:`kernel`). The compiled code is cached on disk
(numba's ``cache=True``: ``__pycache__`` beside the source, or numba's user cache where that
is not writable), so only the first import on a machine pays the compile; a process that
imports the package before it starts workers (``evaluate``, ``sweep``) has compiled them
for its workers too, which then load the cache instead of racing to write it.

The kernels keep the GIL (no ``nogil``): the control loop's thread gives it up only where it
waits, not to MAVSDK's callback threads in the middle of a tick.

A kernel reads numpy, math and its own module's names only, never a function or constant
imported from another module of the package: numba checks only the kernel's own file to
see whether its cached code is stale, so a kernel that inlined another module's function
would keep the old copy after that module changed (``tests/core/test_jit.py`` checks the
rule).

``NUMBA_DISABLE_JIT=1`` runs every kernel as the Python it is written in (for a debugger).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

__all__ = ["as_kernel_array", "kernel"]

F = TypeVar("F", bound=Callable[..., Any])


def kernel(signature: str) -> Callable[[F], F]:
    """Compile the decorated function now, for ``signature`` only (numba's notation, e.g.
    ``"float64[:, ::1](float64[:, ::1], intp[::1])"``), and cache the result on disk."""

    def wrap(fn: F) -> F:
        return cast(F, numba.njit(signature, cache=True, nogil=False, boundscheck=False)(fn))

    return wrap


def as_kernel_array(a: Any, dtype: type = np.float64) -> np.ndarray:
    """``a`` as a kernel's signature takes it: a writeable C-contiguous array of ``dtype``
    (``a`` itself where it already is one; a copy of a read-only view, e.g. a broadcast)."""
    out: np.ndarray = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()
