"""The watchdog: a thread outside the event loop that stops the fleet when the loop stalls.

MAVSDK re-sends the last offboard setpoint by itself (docs/design.md §5), so a stalled
planner or a blocked event loop would leave every vehicle flying its last velocity.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

from apf_mav.control.barrier import TICK_LATENESS_S
from apf_mav.flight.link import VehicleLink

__all__ = ["WATCHDOG_GRACE_S", "WATCHDOG_HOLD_S", "Watchdog"]

#: The watchdog zeroes velocities when no tick has ended for a period plus this (s): the
#: lateness the velocity barrier plans for.
WATCHDOG_GRACE_S = TICK_LATENESS_S
#: ... and commands HOLD itself when the loop stays silent this long after tripping (s).
WATCHDOG_HOLD_S = 2.0
#: How often the watchdog looks (s).
WATCHDOG_POLL_S = 0.01


class Watchdog(threading.Thread):
    """Outside the event loop: zero every velocity when the loop misses a tick.

    The loop calls :meth:`beat` at the end of every tick while it streams setpoints
    (between :meth:`arm` and :meth:`disarm`). If no beat comes for ``period +
    WATCHDOG_GRACE_S``, this thread hands zero velocity to MAVSDK for every vehicle (from
    its own thread, through the synchronous plugin), marks itself :attr:`tripped` (the loop
    aborts when it wakes up), and after :data:`WATCHDOG_HOLD_S` more of silence commands
    HOLD on every vehicle itself.
    """

    def __init__(self, links: Sequence[VehicleLink], period: float) -> None:
        super().__init__(name="apf-mav-watchdog", daemon=True)
        self.links = list(links)
        self.period = period
        self._last = time.monotonic()
        self._armed = False
        self._stop = threading.Event()
        self.tripped_at: float | None = None
        self.stall_started: float | None = None
        self.held = False

    @property
    def tripped(self) -> bool:
        return self.tripped_at is not None

    def beat(self) -> None:
        self._last = time.monotonic()

    def arm(self) -> None:
        self._last = time.monotonic()
        self._armed = True

    def disarm(self) -> None:
        self._armed = False

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> None:
        while not self._stop.wait(WATCHDOG_POLL_S):
            if not self._armed:
                continue
            now = time.monotonic()
            silent = now - self._last
            if self.tripped_at is None and silent > self.period + WATCHDOG_GRACE_S:
                for link in self.links:
                    link.emergency_zero()
                self.stall_started = self._last + self.period
                self.tripped_at = time.monotonic()
            elif (
                self.tripped_at is not None
                and not self.held
                and now - self.tripped_at > WATCHDOG_HOLD_S
                and self._last < self.tripped_at
            ):
                self.held = True
                for link in self.links:
                    link.emergency_hold()
