"""The failsafes of the control loop, as pure functions of (vehicle states, now, config).

Each returns the :class:`~apf_mav.flight.result.Abort` to raise, or ``None``. The flight
calls them every tick, before planning:

- :func:`vehicle_faults` — for every vehicle still commanded: telemetry older than
  ``link_timeout_s`` (the leader too: followers hold), GPS lost, no position for
  ``link_timeout_s``, the commanded mode left without being told (a pilot, an autopilot
  failsafe: no longer commanded, counted as lost), battery below :data:`BATTERY_ABORT`;
- :func:`separation_fault` — two flying vehicles closer than ``min_separation``: all hold,
  and nothing more (moving is the danger).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from apf_mav.core.geometry import FloatArray
from apf_mav.flight.link import VehicleState
from apf_mav.flight.result import Abort

__all__ = ["BATTERY_ABORT", "FleetWatch", "separation_fault", "vehicle_faults"]

#: Battery fraction below which the flight aborts (the mission schema has no threshold of
#: its own; 15 % is PX4's default BAT_LOW_THR warning level).
BATTERY_ABORT = 0.15


@dataclass(frozen=True)
class FleetWatch:
    """What the failsafes know of the fleet: names, the leader, the mission's limits."""

    ids: tuple[str, ...]
    leader: int
    link_timeout_s: float
    min_separation: float
    battery_low: float = BATTERY_ABORT


def vehicle_faults(
    states: Sequence[VehicleState],
    commanded_modes: Sequence[str],
    commanded: np.ndarray,
    now: float,
    watch: FleetWatch,
) -> Abort | None:
    """The abort for the commanded vehicles' faults at ``now`` (monotonic s), if any.

    ``commanded_modes[i]`` is the mode vehicle ``i`` is in while flown (its autopilot's).
    """
    timeout = watch.link_timeout_s
    lost: list[int] = []
    left: list[int] = []  # left the commanded mode: someone else flies it now
    why: list[str] = []
    for i in map(int, np.flatnonzero(commanded)):
        s = states[i]
        name = watch.ids[i]
        age = now - s.last_heard
        pos_age = now - s.sample.received if s.sample is not None else math.inf
        if age > timeout:
            lost.append(i)
            why.append(f"{name}: link lost (no telemetry for {age:.1f} s)")
        elif not s.gps_ok:
            lost.append(i)
            why.append(f"{name}: GPS lost")
        elif pos_age > timeout:
            lost.append(i)
            # Positions and the rest stop together when the link dies; the last message
            # heard may trail the last position by a few streams' periods. Quiet for over
            # half the timeout, the link is the cause, not the position source.
            if age > timeout / 2:
                why.append(
                    f"{name}: link lost (no position for {pos_age:.1f} s, "
                    f"no telemetry for {age:.1f} s)"
                )
            else:
                why.append(f"{name}: no position for {pos_age:.1f} s")
        elif s.mode != commanded_modes[i]:
            left.append(i)
            said = f": {s.statustexts[-1]}" if s.statustexts else ""
            why.append(f"{name}: left {commanded_modes[i]} (now {s.mode}){said}")
        elif s.battery < watch.battery_low:
            why.append(f"{name}: battery low ({s.battery * 100:.0f} %)")
    if not why:
        return None
    if watch.leader in lost or watch.leader in left:
        why.append("leader lost: followers hold")
    return Abort("; ".join(why), lost=lost + left, abandoned=left)


def separation_fault(
    positions: FloatArray, flying: np.ndarray, watch: FleetWatch
) -> tuple[float, Abort | None]:
    """The least separation between the ``flying`` vehicles, and the abort if it is below
    ``min_separation`` (everyone holds)."""
    idx = np.flatnonzero(flying)
    if len(idx) < 2:
        return math.inf, None
    p = positions[idx]
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    a, b = divmod(int(np.argmin(d)), len(idx))
    gap = float(d[a, b])
    if gap >= watch.min_separation:
        return gap, None
    return gap, Abort(
        f"separation {gap:.2f} m between {watch.ids[idx[a]]} and {watch.ids[idx[b]]} "
        f"below flight.min_separation {watch.min_separation:g} m: all hold",
        policy="hold",
    )
