"""Real-time scheduling of the control loop, on request (Linux ``SCHED_FIFO``).

On a machine that does other work too (MAVSDK's own threads, the mock fleet, whatever else a
companion computer runs), the kernel may leave the loop's thread waiting for a core for
milliseconds just when a tick is due: that wait, not the tick's own work, is most of the
tick jitter and of the time from a tick to its last setpoint (``benchmarks/bench_flight.py
--realtime-priority``). ``apf-mav fly --realtime-priority N`` runs the loop's thread
``SCHED_FIFO`` at priority N, so it takes a core as soon as it wakes, and the watchdog's
thread at N + 1, so a loop that spins cannot starve the thread that stops the fleet.

The loop sleeps most of each period, and the kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``) keeps a share of every second for everything
else. Threads the loop's thread starts meanwhile (an executor's, MAVSDK's) inherit its
policy. It needs ``CAP_SYS_NICE`` or an rtprio limit (``ulimit -r``) of at least N + 1;
:func:`check_realtime` says so in one line before anything is connected.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

from apf_mav.errors import UsageError

__all__ = ["check_realtime", "realtime"]


def _limits() -> tuple[int, int]:
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


def check_realtime(priority: int, what: str = "--realtime-priority") -> None:
    """Raise :class:`UsageError` unless this process may run threads ``SCHED_FIFO`` at
    ``priority`` and ``priority`` + 1 (tried on this thread, then put back)."""
    if not hasattr(os, "SCHED_FIFO"):
        raise UsageError(f"{what} {priority}: real-time scheduling needs Linux")
    low, high = _limits()
    if not low <= priority < high:
        raise UsageError(f"{what} {priority}: must be from {low} to {high - 1} (the watchdog "
                         "runs one above)")  # fmt: skip
    with contextlib.suppress(PermissionError), _fifo([(0, priority + 1)]):
        return
    raise UsageError(
        f"{what} {priority}: this process may not use SCHED_FIFO at {priority + 1} "
        "(needs CAP_SYS_NICE, or `ulimit -r` of at least that)"
    )


@contextlib.contextmanager
def realtime(priority: int | None, watchdog: threading.Thread) -> Iterator[None]:
    """This thread ``SCHED_FIFO`` at ``priority`` and the (started) ``watchdog`` thread at
    ``priority`` + 1 while inside, as they were after; nothing with ``None``."""
    if priority is None:
        yield
        return
    assert watchdog.native_id is not None, "the watchdog is started first"
    with _fifo([(watchdog.native_id, priority + 1), (0, priority)]):
        yield


@contextlib.contextmanager
def _fifo(threads: list[tuple[int, int]]) -> Iterator[None]:
    """Each (thread id, 0 for this one) ``SCHED_FIFO`` at its priority, in order; every one
    changed is put back on the way out, whatever happens (a refusal raises PermissionError
    with the ones already changed put back)."""
    saved: list[tuple[int, int, os.sched_param]] = []
    try:
        for tid, priority in threads:
            before = (tid, os.sched_getscheduler(tid), os.sched_getparam(tid))
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            saved.append(before)
        yield
    finally:
        for tid, policy, param in reversed(saved):
            with contextlib.suppress(ProcessLookupError):  # a thread that has ended
                os.sched_setscheduler(tid, policy, param)
