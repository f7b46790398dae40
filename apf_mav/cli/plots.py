"""Plots (matplotlib, headless Agg): a simulation's 3-D paths with the obstacles and ρ_g
over time (``plan --plot``); a replayed flight's paths, clearance, separation, formation
error, speed and altitude (``replay --plot``); an evaluation's success rates, path and
step ratios per row and method (``evaluate --plot``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from apf_mav.core.geometry import FloatArray
from apf_mav.errors import TelemetryError
from apf_mav.logs.replay import ReplaySummary

if TYPE_CHECKING:
    from apf_mav.mission import Mission, Obstacle
    from apf_mav.sim.evaluate import Cell
    from apf_mav.sim.simulate import SimResult


#: Above this many obstacles a scene is a forest: its obstacles are drawn lighter, coarser and
#: cut a little above the highest path, so that the paths stay readable among them.
FOREST_OBSTACLES = 20
#: How far above the highest path a forest's obstacles are drawn (m).
FOREST_CUT = 3.0


def _obstacle_surface(
    ax: Any, obstacle: Obstacle, z_low: float, *, z_high: float = np.inf, forest: bool = False
) -> None:
    theta = np.linspace(0, 2 * np.pi, 16 if forest else 40)
    h = obstacle.height
    top = min(h, z_high)
    z = np.linspace(min(z_low, top), top, 4 if forest else 12)
    if obstacle.type == "cylinder":
        r = np.full_like(z, obstacle.radius)
        colour = "tab:gray"
    else:
        r = obstacle.radius * (h - z) / h
        colour = "tab:brown"
    tt, zz = np.meshgrid(theta, z)
    rr = np.broadcast_to(r[:, None], tt.shape)
    cx, cy = obstacle.center
    ax.plot_surface(
        cx + rr * np.cos(tt), cy + rr * np.sin(tt), zz, color=colour,
        alpha=0.08 if forest else 0.25, linewidth=0, zorder=1,
    )  # fmt: skip


#: Line styles cycled over the vehicles, so that paths on top of each other (followers
#: stacked in one column) stay distinguishable; the colour is each vehicle's own.
LINE_STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P")


def vehicle_styles(n: int) -> list[dict[str, Any]]:
    """One style per vehicle, the same in every panel: colour, line style, marker."""
    colours = [plt.get_cmap("tab10")(k) for k in range(10)]
    return [
        {
            "color": colours[i % len(colours)],
            "linestyle": LINE_STYLES[i % len(LINE_STYLES)],
            "marker": MARKERS[i % len(MARKERS)],
        }
        for i in range(n)
    ]


def _line(style: dict[str, Any]) -> dict[str, Any]:
    """A style for a path: markers thinned out so that they mark, not hide, the line."""
    return {"color": style["color"], "linestyle": style["linestyle"]}


def draw_scene(
    ax: Any,
    mission: Mission,
    paths: np.ndarray,
    labels: list[str],
    styles: list[dict[str, Any]] | None = None,
) -> None:
    """Paths (steps, n, 3) and the mission's obstacles on a 3-D axis."""
    styles = styles or vehicle_styles(len(labels))
    z_low = float(np.nanmin(paths[..., 2])) if paths.size else 0.0
    if mission.ground is not None:
        z_low = max(min(z_low, mission.ground), mission.ground)
    forest = len(mission.obstacles) > FOREST_OBSTACLES
    z_high = float(np.nanmax(paths[..., 2])) + FOREST_CUT if forest and paths.size else np.inf
    # Paths over the obstacles: matplotlib's own depth order hides them in a forest.
    ax.computed_zorder = False
    for obstacle in mission.obstacles:
        _obstacle_surface(ax, obstacle, z_low, z_high=z_high, forest=forest)
    every = max(1, len(paths) // 12)
    for i, label in enumerate(labels):
        ax.plot(paths[:, i, 0], paths[:, i, 1], paths[:, i, 2], lw=1.6 if forest else 1.2,
                label=label, markevery=(i % every, every), marker=styles[i]["marker"],
                markersize=3, zorder=10, **_line(styles[i]))  # fmt: skip
    goal = mission.goal_array
    ax.scatter(*goal, marker="*", s=120, color="red", label="goal", zorder=11)
    if forest:
        ax.text2D(0.02, 0.02, f"obstacles cut {FOREST_CUT:g} m above the highest path",
                  transform=ax.transAxes, fontsize=7, color="0.4")  # fmt: skip
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.legend(loc="upper left", fontsize=7)


def draw_top_view(
    ax: Any,
    mission: Mission,
    paths: np.ndarray,
    labels: list[str],
    styles: list[dict[str, Any]] | None = None,
) -> None:
    """The same from above: obstacles as light discs (a cone at its base), paths distinct."""
    styles = styles or vehicle_styles(len(labels))
    for obstacle in mission.obstacles:
        colour = "tab:gray" if obstacle.type == "cylinder" else "tab:brown"
        ax.add_patch(
            Circle(obstacle.center, obstacle.radius, facecolor=colour, alpha=0.2, linewidth=0)
        )
        ax.add_patch(  # its outline: a disc stays a disc however light
            Circle(obstacle.center, obstacle.radius, fill=False, edgecolor=colour, alpha=0.5,
                   linewidth=0.5)
        )  # fmt: skip
    every = max(1, len(paths) // 12)
    for i, label in enumerate(labels):
        ax.plot(paths[:, i, 0], paths[:, i, 1], lw=1.0, label=label, marker=styles[i]["marker"],
                markevery=(i % every, every), markersize=3, **_line(styles[i]))  # fmt: skip
    ax.plot(*mission.goal_array[:2], marker="*", markersize=12, color="red", linestyle="")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.grid(True, alpha=0.3)


def simulation_figure(mission: Mission, result: SimResult) -> Any:
    """The 3-D paths with the obstacles, a top view, and each drone's distance to its
    target per step; one colour and line style per vehicle in every panel."""
    fig = plt.figure(figsize=(18, 6.2))
    labels = [v.id for v in mission.vehicles]
    styles = vehicle_styles(len(labels))
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    draw_scene(ax3, mission, result.positions, labels, styles)
    ax3.set_title(f"{mission.name}: {result.method}, {result.outcome} in {result.steps} steps")
    top = fig.add_subplot(1, 3, 2)
    draw_top_view(top, mission, result.positions, labels, styles)
    top.set_title("from above")
    ax = fig.add_subplot(1, 3, 3)
    for i, label in enumerate(labels):
        ax.plot(result.goal_distance[:, i], label=label, lw=1.2, **_line(styles[i]))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("step")
    ax.set_ylabel("ρ_g: distance to goal / slot (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_simulation(mission: Mission, result: SimResult, path: str | Path) -> None:
    """:func:`simulation_figure`, written to ``path``."""
    fig = simulation_figure(mission, result)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


#: Line styles and markers cycled per vehicle, so that vehicles flying the same path (a
#: stacked column's clearances to a cylinder, a formation error of zero) stay visible.
_LINESTYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "*", "<", ">")
#: Markers on a series: about this many, each vehicle's shifted by its share of the gap.
_MARKS_PER_SERIES = 12


class _VehicleStyle:
    """One vehicle's look in every panel of the replay plot: its colour, line style and
    marker, and its place (``index`` of ``count`` plotted vehicles) for the marker offset."""

    __slots__ = ("colour", "count", "index", "linestyle", "marker")

    def __init__(
        self,
        colour: tuple[float, ...],
        linestyle: str,
        marker: str,
        index: int,
        count: int,
    ) -> None:
        self.colour = colour
        self.linestyle = linestyle
        self.marker = marker
        self.index = index
        self.count = count

    def kw(self, length: int) -> dict[str, Any]:
        """Line2D keywords for a series of ``length`` points: markers every so many points,
        offset per vehicle so that the markers of coinciding lines do not overlap."""
        every = max(1, length // _MARKS_PER_SERIES)
        return {
            "color": self.colour,
            "linestyle": self.linestyle,
            "marker": self.marker,
            "markersize": 4,
            "markevery": ((self.index * every) // self.count, every),
            "lw": 1.1,
        }

    def handle(self, label: str) -> matplotlib.lines.Line2D:
        """A proxy artist for the figure's one legend."""
        look: dict[str, Any] = {
            "color": self.colour,
            "linestyle": self.linestyle,
            "marker": self.marker,
            "markersize": 4,
            "lw": 1.1,
        }
        return matplotlib.lines.Line2D([], [], label=label, **look)


def _replay_styles(ids: list[str]) -> dict[str, _VehicleStyle]:
    """One colour (and line style, marker) per vehicle for all panels."""
    cmap = matplotlib.colormaps["tab10" if len(ids) <= 10 else "tab20"]
    n = len(ids)
    return {
        name: _VehicleStyle(
            colour=tuple(float(c) for c in cmap(k % cmap.N)),
            linestyle=_LINESTYLES[k % len(_LINESTYLES)],
            marker=_MARKERS[k % len(_MARKERS)],
            index=k,
            count=n,
        )
        for k, name in enumerate(ids)
    }


def replay_figure(summary: ReplaySummary, mission: Mission | None) -> matplotlib.figure.Figure:
    """The replay plot as a Figure (not registered with pyplot): 3-D paths with the
    obstacles; clearance, separation, formation error, speed and altitude over time. Each
    vehicle has one colour, line style and marker in every panel, named in the figure's one
    legend (every vehicle line carries its id as its label); formation error is drawn only
    where the summary measured it, inside the labelled window."""
    fig = matplotlib.figure.Figure(figsize=(15, 9.5))
    ids = [nv.id for nv in summary.named]
    styles = _replay_styles(ids)
    t = summary.track.t
    P = summary.track.positions
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    extra_handles: list[Any] = []
    if mission is not None:
        z_low = float(np.nanmin(P[..., 2])) if np.isfinite(P[..., 2]).any() else 0.0
        if mission.ground is not None:
            z_low = mission.ground
        for obstacle in mission.obstacles:
            _obstacle_surface(ax3, obstacle, z_low)
        goal = mission.goal_array
        extra_handles.append(ax3.scatter(*goal, marker="*", s=120, color="red", label="goal"))
    for k, name in enumerate(ids):
        p = P[:, k]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=name, **styles[name].kw(len(p)))
        ok = np.flatnonzero(np.isfinite(p[:, 0]))
        if len(ok):
            ax3.scatter(*p[ok[0]], marker="o", s=14, color=styles[name].colour)
    ax3.set_xlabel("x east (m)")
    ax3.set_ylabel("y north (m)")
    ax3.set_zlabel("z up (m)")
    ax3.set_title("paths (○ where each starts)", fontsize=9)

    def panel(pos: int, title: str, series: dict[str, FloatArray], ylabel: str) -> Any:
        ax = fig.add_subplot(2, 3, pos)
        for name, y in series.items():
            ax.plot(t, y, label=name, **styles[name].kw(len(y)))
        if len(t) > 1:  # every panel over the whole log, the measured window in context
            ax.set_xlim(float(t[0]), float(t[-1]))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        return ax

    panel(2, "clearance to the nearest obstacle", summary.clearance_t, "m")
    panel(3, "distance to the nearest vehicle", summary.separation_t, "m")
    measured: dict[str, FloatArray] = {}
    if summary.window is not None:
        lo, hi = summary.window
        inside = (t >= lo) & (t <= hi)
        measured = {k: np.where(inside, y, np.nan) for k, y in summary.formation_t.items()}
    ax = panel(4, "formation error (to leader + slot), where measured", measured, "m")
    if summary.window is not None:
        lo, hi = summary.window
        extra_handles.append(
            ax.axvspan(
                lo,
                hi,
                color="tab:green",
                alpha=0.1,
                label=f"formation error measured (t = {lo:.1f}–{hi:.1f} s)",
            )
        )
    else:
        ax.text(0.5, 0.5, "not measured", ha="center", va="center", transform=ax.transAxes)
    ax = fig.add_subplot(2, 3, 5)
    for nv in summary.named:
        speed = np.linalg.norm(nv.log.velocity, axis=1)
        ax.plot(nv.log.t, speed, label=nv.id, **styles[nv.id].kw(len(speed)))
    if len(t) > 1:
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_title("speed", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m/s")
    ax.grid(True, alpha=0.3)
    panel(6, "altitude (z up)", {name: P[:, k, 2] for k, name in enumerate(ids)}, "m")
    handles = [styles[name].handle(name) for name in ids] + extra_handles
    fig.legend(
        handles=handles,
        labels=[str(h.get_label()) for h in handles],
        loc="lower center",
        ncol=min(len(handles), 8),
        fontsize=8,
        frameon=False,
    )
    import textwrap

    title = textwrap.fill(f"{summary.outcome or 'replay'}: {summary.detail}", 150)
    fig.suptitle(title, fontsize=10)
    rows = -(-len(handles) // 8)
    fig.tight_layout(rect=(0.0, 0.03 * rows + 0.01, 1.0, 0.97))
    return fig


def plot_replay(summary: ReplaySummary, mission: Mission | None, path: str | Path) -> None:
    """Write :func:`replay_figure` to ``path`` (any type matplotlib's Agg writes)."""
    fig = replay_figure(summary, mission)
    try:
        fig.savefig(path, dpi=100)
    except OSError as e:
        raise TelemetryError(f"cannot write the plot: {e.strerror or e}", file=path) from None


# --- CLI ----------------------------------------------------------------------------------


def evaluation_figure(
    cells: dict[tuple[str, str], Cell],
    rows: list[str],
    methods: list[str],
    *,
    title: str,
    baseline: str = "traditional",
) -> matplotlib.figure.Figure:
    """``evaluate --plot``: per row and method, the success rate with its 95 % Wilson
    interval, the leader's path over its straight line (mean of successes), and the steps
    to formation-at-goal over ``baseline``'s on the layouts both reached."""
    fig = matplotlib.figure.Figure(figsize=(max(9.0, 1.6 * len(rows) + 4.0), 9.0))
    axes = fig.subplots(3, 1, sharex=True)
    x = np.arange(len(rows))
    width = 0.8 / max(len(methods), 1)
    colours = matplotlib.colormaps["tab10"]
    for k, method in enumerate(methods):
        at = x - 0.4 + width * (k + 0.5)
        found = [cells.get((row, method)) for row in rows]
        rate = np.array([np.nan if c is None else 100 * c.rate for c in found])
        lo = np.array([np.nan if c is None else 100 * c.interval[0] for c in found])
        hi = np.array([np.nan if c is None else 100 * c.interval[1] for c in found])
        style = {"color": colours(k), "label": method}
        axes[0].bar(at, rate, width * 0.9, alpha=0.75, **style)
        err = np.maximum([rate - lo, hi - rate], 0.0)  # rounding: 100 % has hi − rate ≈ −1e-14
        axes[0].errorbar(at, rate, yerr=err, fmt="none", ecolor="black",
                         elinewidth=0.8, capsize=2)  # fmt: skip
        path = [np.nan if c is None or not c.reached else c.path_ratio for c in found]
        axes[1].bar(at, np.array(path) - 1.0, width * 0.9, bottom=1.0, alpha=0.75, **style)
        steps = []
        for row, c in zip(rows, found, strict=True):
            base = cells.get((row, baseline))
            steps.append(np.nan if c is None or base is None else c.steps_against(base))
        axes[2].bar(at, np.array(steps) - 1.0, width * 0.9, bottom=1.0, alpha=0.75, **style)
        for row_k, c in enumerate(found):
            if c is not None and c.collided:
                axes[0].annotate(f"{c.collided} coll.", (at[row_k], 2.0), ha="center",
                                 fontsize=7, color="darkred", rotation=90)  # fmt: skip
    axes[0].set_ylabel("success (%), 95 % interval")
    axes[0].set_ylim(0, 122)  # room for the legend above the 100 % bars
    axes[0].set_yticks(range(0, 101, 20))
    axes[0].set_title(title)
    axes[0].legend(fontsize=8, ncol=min(len(methods), 6), loc="upper center")
    axes[1].set_ylabel("leader path / straight line")
    axes[1].axhline(1.0, color="0.5", lw=0.8)
    axes[2].set_ylabel(f"steps / {baseline}'s\n(layouts both reached)")
    axes[2].axhline(1.0, color="0.5", lw=0.8)
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
    axes[2].set_xticks(x, rows)
    fig.tight_layout()
    return fig


def plot_evaluation(
    cells: dict[tuple[str, str], Cell],
    rows: list[str],
    methods: list[str],
    path: str | Path,
    *,
    title: str,
) -> None:
    """:func:`evaluation_figure`, written to ``path``."""
    evaluation_figure(cells, rows, methods, title=title).savefig(path, dpi=110)
