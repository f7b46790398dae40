"""Plots (matplotlib, headless Agg): a simulation's 3-D paths with the obstacles and ρ_g
over time (``plan --plot``); a replayed flight's paths, clearance, separation, formation
error, speed and altitude (``replay --plot``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from apf_mav.core.geometry import FloatArray
from apf_mav.errors import TelemetryError
from apf_mav.logs.replay import ReplaySummary

if TYPE_CHECKING:
    from apf_mav.mission import Mission, Obstacle
    from apf_mav.sim.simulate import SimResult


def _obstacle_surface(ax: Any, obstacle: Obstacle, z_low: float) -> None:
    theta = np.linspace(0, 2 * np.pi, 40)
    h = obstacle.height
    z = np.linspace(min(z_low, h), h, 12)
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
        cx + rr * np.cos(tt), cy + rr * np.sin(tt), zz, color=colour, alpha=0.25, linewidth=0
    )


def draw_scene(ax: Any, mission: Mission, paths: np.ndarray, labels: list[str]) -> None:
    """Paths (steps, n, 3) and the mission's obstacles on a 3-D axis."""
    z_low = float(np.nanmin(paths[..., 2])) if paths.size else 0.0
    if mission.ground is not None:
        z_low = max(min(z_low, mission.ground), mission.ground)
    for obstacle in mission.obstacles:
        _obstacle_surface(ax, obstacle, z_low)
    for i, label in enumerate(labels):
        ax.plot(paths[:, i, 0], paths[:, i, 1], paths[:, i, 2], lw=1.2, label=label)
        ax.scatter(*paths[0, i], marker="o", s=12)
    goal = mission.goal_array
    ax.scatter(*goal, marker="*", s=120, color="red", label="goal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.legend(loc="upper left", fontsize=7)


def plot_simulation(mission: Mission, result: SimResult, path: str | Path) -> None:
    """3-D paths and obstacles, and each drone's distance to its target per step."""
    fig = plt.figure(figsize=(13, 6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    labels = [v.id for v in mission.vehicles]
    draw_scene(ax3, mission, result.positions, labels)
    ax3.set_title(f"{mission.name}: {result.method}, {result.outcome} in {result.steps} steps")
    ax = fig.add_subplot(1, 2, 2)
    for i, label in enumerate(labels):
        ax.plot(result.goal_distance[:, i], label=label, lw=1.2)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("step")
    ax.set_ylabel("ρ_g: distance to goal / slot (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_replay(summary: ReplaySummary, mission: Mission | None, path: str | Path) -> None:
    """3-D paths with the obstacles; clearance, separation, formation error and speed."""
    fig = plt.figure(figsize=(15, 9))
    ax3 = fig.add_subplot(2, 3, 1, projection="3d")
    ids = [nv.id for nv in summary.named]
    t = summary.track.t
    if mission is not None:
        draw_scene(ax3, mission, summary.track.positions, ids)
    else:
        for k, name in enumerate(ids):
            p = summary.track.positions[:, k]
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.2, label=name)
        ax3.legend(fontsize=7)
    ax3.set_title(f"{summary.outcome or 'replay'}: {summary.detail}"[:90], fontsize=8)

    def panel(pos: int, title: str, series: dict[str, FloatArray], ylabel: str) -> None:
        ax = fig.add_subplot(2, 3, pos)
        for name, y in series.items():
            ax.plot(t, y, lw=1.0, label=name)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if series:
            ax.legend(fontsize=7)

    panel(2, "clearance to the nearest obstacle", summary.clearance_t, "m")
    panel(3, "distance to the nearest vehicle", summary.separation_t, "m")
    panel(4, "formation error (to leader + slot)", summary.formation_t, "m")
    if summary.window is not None:
        fig.axes[-1].axvspan(*summary.window, color="tab:green", alpha=0.08, label="measured")
    ax = fig.add_subplot(2, 3, 5)
    for nv in summary.named:
        ax.plot(nv.log.t, np.linalg.norm(nv.log.velocity, axis=1), lw=1.0, label=nv.id)
    ax.set_title("speed", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m/s")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax = fig.add_subplot(2, 3, 6)
    for k, nv in enumerate(summary.named):
        ax.plot(t, summary.track.positions[:, k, 2], lw=1.0, label=nv.id)
    ax.set_title("altitude (z up)", fontsize=9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as e:
        raise TelemetryError(f"cannot write the plot: {e.strerror or e}", file=path) from None
    finally:
        plt.close(fig)


# --- CLI ----------------------------------------------------------------------------------
