"""``plan --plot``: one style per vehicle across panels, stacked paths told apart."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from apf_mav.cli.plots import simulation_figure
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
