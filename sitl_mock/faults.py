"""Fault injection: what can go wrong with a vehicle, and when.

Times are seconds of fleet time (since the fleet started; ``MockFleet.time`` reads it). A
window ``(t1, t2)`` is active for ``t1 <= t < t2``; ``t2`` may be ``math.inf``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from sitl_mock.vehicle import Vehicle

__all__ = ["FaultSpecError", "VehicleFaults", "parse_window"]

Window = tuple[float, float]


class FaultSpecError(ValueError):
    """A fault given on the command line could not be read."""

    def __init__(self, spec: str, why: str) -> None:
        self.spec = spec
        self.why = why
        super().__init__(f"bad fault spec {spec!r}: {why}")


@dataclass
class VehicleFaults:
    """The fault knobs of one vehicle (all off by default)."""

    link_loss: list[Window] = field(default_factory=list)
    """Windows in which every packet, both ways, is lost."""
    drop_probability: float = 0.0
    """Independent loss probability of each packet, both ways (seeded RNG)."""
    deny_arming: bool = False
    """Refuse every arm command although the vehicle reports armable."""
    reject_offboard: bool = False
    """Refuse every switch to OFFBOARD."""
    gps_loss: list[Window] = field(default_factory=list)
    """Windows without GPS: no position telemetry, GPS unhealthy, descend if flying."""
    battery_low_at: float | None = None
    """From this time the battery reads below BAT_LOW_THR (a warning)."""
    battery_critical_at: float | None = None
    """From this time the battery reads below BAT_CRIT_THR (COM_LOW_BAT_ACT failsafe)."""
    never_healthy: bool = False
    """Sensors never report healthy; the vehicle is never armable."""
    seed: int = 0
    rng: random.Random = field(default_factory=random.Random, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop_probability <= 1.0:
            raise ValueError(f"drop_probability must be in [0, 1], got {self.drop_probability}")
        self.rng.seed(self.seed)

    def link_down(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.link_loss)

    def drop(self, t: float) -> bool:
        """Whether the packet passing now is lost."""
        if self.link_down(t):
            return True
        return self.drop_probability > 0.0 and self.rng.random() < self.drop_probability

    def apply(self, v: Vehicle, t: float) -> None:
        """Write the state of the knobs at time ``t`` into the vehicle."""
        v.gps_ok = not any(a <= t < b for a, b in self.gps_loss)
        v.never_healthy = self.never_healthy
        v.deny_arming = self.deny_arming
        v.reject_offboard = self.reject_offboard
        if self.battery_critical_at is not None and t >= self.battery_critical_at:
            v.battery_fault = "critical"
        elif self.battery_low_at is not None and t >= self.battery_low_at:
            v.battery_fault = "low"
        else:
            v.battery_fault = None


def parse_window(spec: str) -> Window:
    """``"T1:T2"`` or ``"T1"`` (until the end) to a window."""
    parts = spec.split(":")
    try:
        t1 = float(parts[0])
        t2 = float(parts[1]) if len(parts) > 1 and parts[1] else math.inf
    except (ValueError, IndexError) as e:
        raise FaultSpecError(spec, "expected T1[:T2] in seconds") from e
    if len(parts) > 2 or t2 < t1:
        raise FaultSpecError(spec, "expected T1[:T2] with T1 <= T2")
    return (t1, t2)
