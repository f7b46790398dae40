"""The terminal face of ``apf-mav fly``: a rich live table while flying, a summary after.

Per vehicle: flight mode, armed, ENU position, distance to its target this tick, setpoint
rate (per second, over the last second), link age. The flight calls :meth:`LiveView.update`
about four times a second from its event loop; rendering costs nothing between calls.
"""

from __future__ import annotations

import time
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console
from rich.live import Live
from rich.markup import escape
from rich.table import Table

from apf_mav.cli.common import formation_line

if TYPE_CHECKING:
    from apf_mav.flight import FlightResult, FlightSnapshot

__all__ = ["LiveView", "print_summary"]


#: Without a live view, a progress line this often (s).
PROGRESS_PERIOD_S = 5.0


class LiveView:
    """``with LiveView(console) as view: ... view.update(snapshot)``: a live table on a
    terminal; otherwise (output to a file or a pipe, or ``live=False``) one progress line
    every :data:`PROGRESS_PERIOD_S`."""

    def __init__(self, console: Console, live: bool = True) -> None:
        self.console = console
        self.live = live and console.is_terminal
        self._live = Live(console=console, auto_refresh=False, transient=False)
        self._next_line = 0.0
        self._last_counts: np.ndarray | None = None
        self._last_time = time.monotonic()
        self._rates: np.ndarray | None = None

    def __enter__(self) -> LiveView:
        if self.live:
            self._live.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.live:
            self._live.stop()

    def update(self, snap: FlightSnapshot) -> None:
        if not self.live:
            if snap.elapsed >= self._next_line:
                self._next_line = snap.elapsed + PROGRESS_PERIOD_S
                self.console.print(progress_line(snap), highlight=False, soft_wrap=True)
            return
        now = time.monotonic()
        counts = np.array([float(v.setpoints_sent) for v in snap.vehicles])
        if self._last_counts is not None and now - self._last_time >= 1.0:
            self._rates = (counts - self._last_counts) / (now - self._last_time)
            self._last_counts, self._last_time = counts, now
        elif self._last_counts is None:
            self._last_counts, self._last_time = counts, now
        self._live.update(self.render(snap), refresh=True)

    def render(self, snap: FlightSnapshot) -> Table:
        said = [f"{v.id}: {v.said}" for v in snap.vehicles if v.said]
        lines = [x for x in (snap.last_event, said[-1] if said else None) if x]
        table = Table(
            "vehicle", "sys", "mode", "armed", "x", "y", "z", "to target", "sp/s", "link age",
            title=f"{snap.mission} — {snap.phase} — {snap.elapsed:5.1f} s",
            caption="\n".join(escape(x) for x in lines) or None,
        )  # fmt: skip
        for i, v in enumerate(snap.vehicles):
            pos = v.position
            d = v.to_target
            rate = "—" if self._rates is None else f"{self._rates[i]:.0f}"
            colour = "red" if v.lost else ("green" if v.commanded else "")
            table.add_row(
                f"[{colour}]{escape(v.id)}[/]" if colour else escape(v.id),
                str(v.system_id),
                v.mode,
                "yes" if v.armed else "no",
                f"{pos[0]:.1f}",
                f"{pos[1]:.1f}",
                f"{pos[2]:.1f}",
                "—" if not np.isfinite(d) else f"{d:.1f} m",
                rate,
                f"{v.link_age:.2f} s" if np.isfinite(v.link_age) else "—",
            )
        return table


def progress_line(snap: FlightSnapshot) -> str:
    """The flight in one line: time, phase, where each vehicle is and how far from its
    target, the latest event."""
    def one(v: Any) -> str:
        z = v.position[2]
        d = v.to_target
        where = f"z {z:.1f}" if np.isfinite(z) else "no position"
        to = f", {d:.1f} m to go" if np.isfinite(d) else ""
        lost = " LOST" if v.lost else ""
        return f"{v.id} {v.mode} {where}{to}{lost}"

    vehicles = "; ".join(one(v) for v in snap.vehicles)
    event = f" | {snap.last_event.strip()}" if snap.last_event else ""
    return f"{snap.elapsed:6.1f} s {snap.phase}: {vehicles}{event}"


def print_summary(out: Console, result: FlightResult, mock: dict[str, Any] | None) -> None:
    colour = {"arrived": "green", "aborted": "red", "interrupted": "yellow"}.get(
        result.outcome, "red"
    )
    # An interrupted flight gets its own line on stderr ("interrupted by SIGINT: landed …"),
    # so the summary does not say the same words twice; the others get their detail here.
    head = (
        "stopped"
        if result.outcome == "interrupted"
        else f"{result.outcome} ({escape(result.detail)})"
    )
    out.print(
        f"[bold {colour}]{head}[/] after {result.duration_s:.1f} s, {result.ticks} ticks"
    )
    table = Table("vehicle", "path (m)", "at arrival (m)", "now")
    for i, name in enumerate(result.ids):
        err = "—" if result.arrival_errors is None else f"{result.arrival_errors[i]:.2f}"
        end = result.final_states[i]
        table.add_row(escape(name), f"{result.path_lengths[i]:.1f}", err, escape(end.doing))
    out.print(table)
    sep = "—" if not np.isfinite(result.min_separation) else f"{result.min_separation:.2f} m"
    clr = "—" if not np.isfinite(result.min_clearance) else f"{result.min_clearance:.2f} m"
    out.print(f"min obstacle clearance {clr}, min separation {sep}")
    line = formation_line(result.formation_stats, result.mission_slot_stats, "every tick")
    if line:
        out.print(f"formation error in the mission {line}")
    if mock is not None:
        out.print(
            f"mock referee: {mock.get('collisions', '?')} collision(s), "
            f"errors {len(mock.get('errors', []))}"
        )
    if result.tlog is not None:
        out.print(f"flight log: {result.tlog}")
