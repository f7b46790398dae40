"""``replay --plot``, inspected without eyes: the Figure's lines, spans and legends.

The six-vehicle formation has two stacked columns (f1 above f2; f3, f4, f5): their
clearances to the (vertical) cylinders are identical, and every formation error is about
zero, so each vehicle's line must differ from the others' in more than colour.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from apf_mav.cli.plots import plot_replay
from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import ReplaySummary, summarise
from tests.logs.fleet_synth import fleet_log, fleet_mission
from tests.logs.synth import ORIGIN

IDS = ["leader", "f1", "f2", "f3", "f4", "f5"]


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> ReplaySummary:
    """Take-off (3 s), the mission (20 s), 1 s of hold, arrival, 3 s of return."""
    b = fleet_log(
        hold_for=1.0,
        climb=3.0,
        land=3.0,
        events=[(20.5, "arrived: leader 0.00 m from the goal, worst follower 0.00 m")],
    )
    path = b.save(tmp_path_factory.mktemp("plot") / "fleet.tlog")
    return summarise(read_log(path, origin=ORIGIN), fleet_mission())


@pytest.fixture(scope="module")
def figure(flown: ReplaySummary) -> Any:
    from apf_mav.cli.plots import replay_figure  # the Figure plot_replay writes

    return replay_figure(flown, fleet_mission())


def _vehicle_lines(ax: Any) -> dict[str, Any]:
    return {str(line.get_label()): line for line in ax.get_lines() if line.get_label() in IDS}


def _formation_axes(figure: Any) -> Any:
    return next(ax for ax in figure.axes if ax.get_title().startswith("formation error"))


def test_one_colour_per_vehicle_in_every_panel_and_one_legend(figure: Any) -> None:
    colours: dict[str, set[tuple[float, ...]]] = defaultdict(set)
    panels: dict[str, int] = defaultdict(int)
    for ax in figure.axes:
        for name, line in _vehicle_lines(ax).items():
            colours[name].add(tuple(np.round(to_rgba(line.get_color()), 6)))
            panels[name] += 1
    assert sorted(colours) == sorted(IDS)
    for name in IDS:
        assert len(colours[name]) == 1, (name, colours[name])
        # paths, clearance, separation, formation error (followers), speed, altitude
        assert panels[name] == (5 if name == "leader" else 6), name
    assert len({next(iter(c)) for c in colours.values()}) == len(IDS)  # all different
    # One legend, the figure's: no panel has its own.
    assert all(ax.get_legend() is None for ax in figure.axes)
    assert len(figure.legends) == 1
    labels = [t.get_text() for t in figure.legends[0].get_texts()]
    assert labels[: len(IDS)] == IDS and "goal" in labels


def test_the_measured_window_is_labelled_and_in_the_legend(
    figure: Any, flown: ReplaySummary
) -> None:
    assert flown.window is not None
    lo, hi = flown.window
    ax = _formation_axes(figure)
    spans = [p for p in ax.patches if "measured" in str(p.get_label())]
    assert len(spans) == 1
    assert f"t = {lo:.1f}–{hi:.1f} s" in str(spans[0].get_label())
    labels = [t.get_text() for t in figure.legends[0].get_texts()]
    assert str(spans[0].get_label()) in labels


def test_formation_error_is_drawn_only_inside_the_window(figure: Any, flown: ReplaySummary) -> None:
    """Before the mission (the followers on the ground, 20 m off their slots) and during
    the return (flying off them), the error is large, and not the formation's."""
    assert flown.window is not None
    lo, hi = flown.window
    lines = _vehicle_lines(_formation_axes(figure))
    assert sorted(lines) == sorted(IDS[1:])
    for name, line in lines.items():
        x = np.asarray(line.get_xdata(), float)
        y = np.asarray(line.get_ydata(), float)
        drawn = np.isfinite(y)
        assert drawn.any(), name
        assert (x[drawn] >= lo - 1e-9).all() and (x[drawn] <= hi + 1e-9).all(), name
        assert np.nanmax(y) < 0.05, name
    # The summary's own series agree: the figures are the window's only.
    for name in IDS[1:]:
        series = flown.formation_t[name]
        t = flown.track.t
        assert not np.isfinite(series[(t < lo) | (t > hi)]).any()


def test_stacked_vehicles_lines_are_told_apart(figure: Any, flown: ReplaySummary) -> None:
    """f3, f4 and f5 have the same clearance at every instant: their lines differ in line
    style or marker, and their markers sit at different samples."""
    ax = next(a for a in figure.axes if a.get_title().startswith("clearance"))
    lines = _vehicle_lines(ax)
    ys = [np.asarray(lines[n].get_ydata(), float) for n in ("f3", "f4", "f5")]
    np.testing.assert_allclose(ys[0], ys[1], atol=0.02)  # really on top of each other
    for ax in figure.axes:
        lines = _vehicle_lines(ax)
        looks = {(ln.get_linestyle(), ln.get_marker()) for ln in lines.values()}
        assert len(looks) == len(lines), ax.get_title()
        starts = {ln.get_markevery()[0] for ln in lines.values()}
        assert len(starts) == len(lines), ax.get_title()


def test_plot_replay_still_writes_the_file(tmp_path: Path, flown: ReplaySummary) -> None:
    png = tmp_path / "replay.png"
    plot_replay(flown, fleet_mission(), png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = tmp_path / "replay.svg"
    plot_replay(flown, None, svg)  # without a mission too
    assert b"<svg" in svg.read_bytes()[:500]
