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

if TYPE_CHECKING:
    from apf_mav.flight import FlightResult, FlightSnapshot

__all__ = ["LiveView", "print_summary"]


class LiveView:
    """``with LiveView(console) as view: ... view.update(flight)``."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._live = Live(console=console, auto_refresh=False, transient=False)
        self._last_counts: np.ndarray | None = None
        self._last_time = time.monotonic()
        self._rates: np.ndarray | None = None

    def __enter__(self) -> LiveView:
        if self.console.is_terminal:
            self._live.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.console.is_terminal:
            self._live.stop()

    def update(self, snap: FlightSnapshot) -> None:
        if not self.console.is_terminal:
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
        table = Table(
            "vehicle", "sys", "mode", "armed", "x", "y", "z", "to target", "sp/s", "link age",
            title=f"{snap.mission} — {snap.phase} — {snap.elapsed:5.1f} s",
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


def print_summary(out: Console, result: FlightResult, mock: dict[str, Any] | None) -> None:
    colour = {"arrived": "green", "aborted": "red", "interrupted": "yellow"}.get(
        result.outcome, "red"
    )
    out.print(
        f"[bold]{result.outcome}[/] ([{colour}]{escape(result.detail)}[/]) after "
        f"{result.duration_s:.1f} s, {result.ticks} ticks"
    )
    table = Table("vehicle", "path (m)", "at arrival (m)", "final mode", "armed", "in air")
    for i, name in enumerate(result.ids):
        err = "—" if result.arrival_errors is None else f"{result.arrival_errors[i]:.2f}"
        mode, armed, in_air = result.final_states[i]
        table.add_row(
            escape(name), f"{result.path_lengths[i]:.1f}", err, mode,
            "yes" if armed else "no", "yes" if in_air else "no",
        )  # fmt: skip
    out.print(table)
    sep = "—" if not np.isfinite(result.min_separation) else f"{result.min_separation:.2f} m"
    clr = "—" if not np.isfinite(result.min_clearance) else f"{result.min_clearance:.2f} m"
    out.print(
        f"min obstacle clearance {clr}, min separation {sep}, "
        f"max formation error {result.max_formation_error:.2f} m"
    )
    if mock is not None:
        out.print(
            f"mock referee: {mock.get('collisions', '?')} collision(s), "
            f"errors {len(mock.get('errors', []))}"
        )
    if result.tlog is not None:
        out.print(f"flight log: {result.tlog}")
