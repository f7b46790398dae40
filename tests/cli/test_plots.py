"""``plan --plot``: one style per vehicle across panels, stacked paths told apart, a forest
readable; ``evaluate --plot``: every rate with its interval."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from apf_mav.cli.plots import FOREST_CUT, simulation_figure
from apf_mav.mission import Mission
from apf_mav.sim.simulate import simulate
from tests.support.paths import MISSIONS


def test_stacked_followers_and_colours_are_told_apart(tmp_path: Path) -> None:
    """Table 3 stacks f1 over f2 (and f3, f4, f5): from above their paths coincide, so each
    vehicle has its own line style as well as its own colour, the same in every panel."""
    mission = Mission.from_yaml(MISSIONS / "paper_formation.yaml")
    result = simulate(mission, max_steps=200)
    fig = simulation_figure(mission, result)
    try:
        ids = [v.id for v in mission.vehicles]
        per_axes = []
        for ax in fig.axes:
            lines = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_label() in ids}
            if len(lines) == len(ids):
                per_axes.append(lines)
        assert len(per_axes) == 3  # 3-D, top view, ρ_g
        for vid in ids:
            assert len({str(lines[vid].get_color()) for lines in per_axes}) == 1, vid
        top = per_axes[1]
        styles = {(str(top[v].get_color()), top[v].get_linestyle()) for v in ids}
        assert len(styles) == len(ids)
        assert top["f1"].get_linestyle() != top["f2"].get_linestyle()  # the stacked pair
    finally:
        plt.close(fig)


def test_a_forest_scene_draws_its_paths_over_light_cut_obstacles() -> None:
    """``plan --plot`` of the shipped forest: 100 obstacles drawn light and cut a little above
    the highest path, the paths drawn over them (not hidden by matplotlib's depth order)."""
    mission = Mission.from_yaml(MISSIONS / "forest.yaml")
    result = simulate(mission, max_steps=300)
    fig = simulation_figure(mission, result)
    try:
        ax3 = fig.axes[0]
        surfaces = ax3.collections[: len(mission.obstacles)]
        assert len(surfaces) == len(mission.obstacles)
        assert max(float(s.get_alpha() or 1.0) for s in surfaces) <= 0.1
        top = float(result.positions[..., 2].max()) + FOREST_CUT
        tallest = max(o.height for o in mission.obstacles)
        # the scene's height is set by the cut obstacles, not the 40 m trees
        assert top < tallest - 10.0
        assert ax3.get_zlim()[1] <= top + 0.1 * (top - float(np.min(ax3.get_zlim())))
        assert not ax3.computed_zorder
        paths = [ln for ln in ax3.get_lines() if ln.get_label() in mission.ids]
        assert len(paths) == len(mission.ids)
        assert min(ln.get_zorder() for ln in paths) > max(s.get_zorder() for s in surfaces)
    finally:
        plt.close(fig)


def test_evaluation_plot_shows_each_rate_with_its_interval() -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    from apf_mav.cli.plots import evaluation_figure
    from apf_mav.planner import METHODS
    from apf_mav.sim import evaluate as ev

    cells, _ = ev.evaluate(trials=4, seed=0, rows=["near", "type2"], workers=1)
    methods: list[str] = list(METHODS)
    fig = evaluation_figure(cells, ["near", "type2"], methods, title="t")
    rates = fig.axes[0]
    bars = [p for p in rates.patches if isinstance(p, Rectangle)]
    assert len(bars) == 2 * len(methods)
    heights = sorted(round(b.get_height(), 6) for b in bars)
    rows = ("near", "type2")
    want = sorted(round(100 * cells[(row, m)].rate, 6) for m in methods for row in rows)
    assert heights == want
    # each bar has its Wilson interval: an error bar from lo to hi
    bars_err = [c for c in rates.collections if isinstance(c, LineCollection)]
    segments = [seg for c in bars_err for seg in c.get_segments()]
    spans = sorted((round(float(s[0][1]), 6), round(float(s[1][1]), 6)) for s in segments)
    intervals = sorted(
        (round(100 * cells[(row, m)].interval[0], 6), round(100 * cells[(row, m)].interval[1], 6))
        for m in methods
        for row in ("near", "type2")
    )
    assert spans == intervals
