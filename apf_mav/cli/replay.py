"""``apf-mav replay LOG``: measure, plot, re-plan, export and re-stream a recorded flight.

Every argument is checked before any work (a bad ``--plot``, ``--csv``, ``--stream``,
``--speed`` or ``--set`` is refused at once, naming the option), and with ``--mission``
the log's vehicles must be the mission's before anything is measured.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from apf_mav.cli.common import MISSION_HELP, check_directory, check_image, escape
from apf_mav.errors import MissionError, UsageError
from apf_mav.logs.export import stream, stream_url_problem, write_csv
from apf_mav.logs.reader import read_logs
from apf_mav.logs.replan import replan
from apf_mav.logs.replay import ReplaySummary, VehicleSummary, match_mission, summarise
from apf_mav.logs.series import TelemetryLog
from apf_mav.mission import Mission, parse_override
from apf_mav.mission.shipped import resolve

__all__ = ["add_parser", "print_summary", "run"]

#: How an outcome is coloured: green for the formation at the goal, red for a contact.
OUTCOME_COLOURS = {"reached": "green", "collided": "red", "aborted": "red"}


def _m(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.2f}"


def _clearance(v: VehicleSummary) -> str:
    return "\n".join(f"{k} {_m(x)}" for k, x in v.clearance.items()) or "—"


def _separation(v: VehicleSummary) -> str:
    return "\n".join(f"{escape(k)} {_m(x)}" for k, x in v.separation.items()) or "—"


def _formation(v: VehicleSummary) -> str:
    """To the mission's slot; first to the slot flown where the log has the planner's."""
    fe, flown = v.formation_error, v.flown_slot_error
    if fe is None:
        return "—"
    text = f"{fe[0]:.2f} / {fe[1]:.2f} / {fe[2]:.2f}"
    if flown is None:
        return text
    return f"flown {flown[0]:.2f} / {flown[1]:.2f} / {flown[2]:.2f}\nmission {text}"


def _modes(v: VehicleSummary) -> str:
    return "\n".join(f"{escape(k)} {x:.1f}" for k, x in v.modes.items()) or "—"


def _vehicle(v: VehicleSummary) -> str:
    return f"{escape(v.id)} ({v.system_id})"


def _wide_table(s: ReplaySummary) -> Table:
    """Everything in one table (``--wide``): about 150 columns."""
    table = Table(
        "vehicle",
        "flight time (s)",
        "path (m)",
        "max speed (m/s)",
        "min clearance (m)",
        "min separation (m)",
        "formation error mean / p95 / max (m)",
        "time in mode (s)",
    )
    for v in s.vehicles:
        table.add_row(
            _vehicle(v),
            f"{v.flight_time:.1f}",
            f"{v.path_length:.2f}",
            f"{v.max_speed:.2f}",
            _clearance(v),
            _separation(v),
            _formation(v),
            _modes(v),
        )
    return table


def _narrow_tables(s: ReplaySummary) -> list[Table]:
    """The same figures in two tables that fit 80 columns: how each vehicle flew, and how
    close it came to obstacles, to the others and to its slot."""
    flown = Table("vehicle", "flight (s)", "path (m)", "max speed (m/s)", "time in mode (s)")
    near = Table(
        "vehicle",
        "min clearance (m)",
        "min separation (m)",
        "formation error (m)",
        caption=(
            "formation error: mean / p95 / max over the measured window, to the slot flown "
            "(the mission's, narrowed past obstacles: the planner's record) and to the "
            "mission's slot"
        ),
        caption_justify="left",
    )
    for table in (flown, near):
        for column in table.columns[1:]:
            column.overflow = "fold"
    for v in s.vehicles:
        flown.add_row(
            _vehicle(v),
            f"{v.flight_time:.1f}",
            f"{v.path_length:.2f}",
            f"{v.max_speed:.2f}",
            _modes(v),
        )
        near.add_row(_vehicle(v), _clearance(v), _separation(v), _formation(v))
    return [flown, near]


def print_summary(
    out: Console, log: TelemetryLog, s: ReplaySummary, name: str, *, wide: bool = False
) -> None:
    """The summary: the log, one table per kind of figure (one wide table with ``wide``),
    the mission's agreement with the log, the outcome, the measured window, the flight's
    own word."""
    out.print(
        f"[bold]{escape(str(log.path))}[/] ({log.format}): {log.records} records, "
        f"{log.duration:.1f} s, {len(log.vehicles)} vehicle(s); frame: "
        f"{escape(log.origin_source)}{'' if not name else f' ({escape(name)})'}"
    )
    if log.skipped:
        out.print(
            f"[yellow]skipped {log.skipped} corrupt or truncated record(s) "
            f"({log.skipped_bytes} bytes); the summary covers the rest[/]"
        )
    if log.clock_steps:
        out.print(
            f"the recording's clock was set {log.clock_steps} time(s) during the log: "
            "its steps are taken out of the times"
        )
    if s.match is not None and not s.match.agrees:
        out.print(f"[yellow]warning: {escape(s.match.describe())}[/]")
    for table in [_wide_table(s)] if wide else _narrow_tables(s):
        out.print(table)
    colour = OUTCOME_COLOURS.get(s.outcome or "", "yellow")
    outcome = s.outcome or "unknown"
    out.print(f"outcome: [{colour}]{outcome}[/] — {escape(s.detail)}")
    if s.window is not None:
        out.print(f"formation error measured from t = {s.window[0]:.1f} s to {s.window[1]:.1f} s")
    if s.reported is not None:
        out.print(f"the flight reported: {escape(s.reported)}")


def _overridden(mission: Mission, sets: list[str]) -> Mission:
    """The mission with the ``--set`` overrides, or a usage error naming the one refused."""
    keys: list[tuple[str, str]] = []
    for text in sets:
        try:
            keys.append((text, parse_override(text)[0]))
        except MissionError as e:
            raise UsageError(f"--set {text}: {e.problem}") from None
    try:
        return mission.with_overrides(dict(parse_override(text) for text in sets))
    except MissionError as e:
        path = e.path or ""
        culprit = next((t for t, k in keys if k == path), None)
        culprit = culprit or next((t for t, k in keys if path and k.startswith(path)), None)
        if culprit is None:
            raise UsageError(f"--set: {path + ': ' if path else ''}{e.problem}") from None
        raise UsageError(f"--set {culprit}: {path}: {e.problem}") from None


def _check_options(args: argparse.Namespace) -> None:
    """Every option that needs no file read, refused before any work."""
    if args.set and not args.replan:
        raise UsageError("--set only changes what --replan computes: add --replan")
    if args.replan and not args.mission:
        raise UsageError("--replan needs --mission (the planner to run)")
    if args.speed is not None:
        if not args.stream:
            raise UsageError("--speed only paces --stream: add --stream URL")
        if not (args.speed > 0 and math.isfinite(args.speed)):
            raise UsageError(
                f"--speed {args.speed:g}: must be > 0 and finite (a multiple of real time)"
            )
    seen: dict[Path, str] = {}
    for name in args.log:
        key = Path(name).resolve()
        if key in seen:
            also = "" if seen[key] == name else f" (also as {seen[key]})"
            raise UsageError(f"{name}: given twice{also}: its records would count twice")
        seen[key] = name
    if args.stream and len(args.log) > 1:
        raise UsageError("--stream re-sends one .tlog's records: give one LOG")
    if args.stream:
        problem = stream_url_problem(args.stream)
        if problem is not None:
            raise UsageError(f"--stream {args.stream}: {problem}")
    if args.plot:
        check_image(args.plot, "--plot")
    if args.csv:
        check_directory(args.csv, "--csv")


def run(args: argparse.Namespace, out: Console) -> int:
    _check_options(args)
    mission = Mission.from_yaml(resolve(args.mission)) if args.mission else None
    runs: list[tuple[str, Mission]] = []
    if mission is not None and args.replan:
        runs.append(("recorded mission", mission))
        if args.set:
            runs.append((", ".join(args.set), _overridden(mission, args.set)))
    origin = None
    if mission is not None and mission.origin is not None:
        o = mission.origin
        origin = (o.lat, o.lon, o.alt)
    log = read_logs(args.log, origin=origin)
    if args.stream and log.format != "tlog":
        raise UsageError(f"--stream re-sends .tlog records; {args.log[0]} is a {log.format}")
    if mission is not None:
        match = match_mission(log, mission)
        if match.fatal:
            raise UsageError(
                f"--mission {args.mission}: not the mission of this log: {match.describe()}"
            )
    summary = summarise(log, mission)
    print_summary(out, log, summary, mission.name if mission is not None else "", wide=args.wide)
    if runs:
        assert mission is not None
        table = Table("planner", *[f"{v.id} max / RMS (m/s)" for v in mission.vehicles])
        for label, m in runs:
            r = replan(log, m)
            table.add_row(
                escape(label),
                *[
                    f"{_m(r.max_diff[v.id])} / {_m(r.rms_diff[v.id])} ({r.compared[v.id]})"
                    for v in mission.vehicles
                ],
            )
        span = (
            "every tick"
            if r.window is None
            else f"the mission phase, t = {r.window[0]:.1f} to {r.window[1]:.1f} s"
        )
        out.print(f"re-planned vs recorded setpoints over {span}: |Δv| max / RMS (ticks compared)")
        out.print(table)
    if args.csv:
        files = write_csv(log, mission, args.csv)
        out.print(f"{len(files)} CSV file(s) written to {escape(str(args.csv))}")
    if args.plot:
        from apf_mav.cli.plots import plot_replay

        plot_replay(summary, mission, args.plot)
        out.print(f"plot written to {escape(str(args.plot))}")
    if args.stream:
        speed = 1.0 if args.speed is None else args.speed
        out.print(f"streaming to {escape(args.stream)} at ×{speed:g} ...")
        sent = stream(log, args.stream, speed)
        out.print(f"{sent} packets sent")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``replay`` verb to the ``apf-mav`` parser's subparsers."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay",
        help="summarise, plot, re-plan, export or re-stream a .tlog / .ulg",
        description="Measure a recorded flight (any MAVLink .tlog, or a PX4 ULog): flight "
        "time, path, speed, modes, clearances, separations, formation error and the outcome "
        "(collided, interrupted, aborted, reached, trapped, timeout; a flight's own ending "
        "events are taken at their word). With --mission, the log's vehicles must be the "
        "mission's. Every option is checked before any work.",
    )
    p.add_argument(
        "log", metavar="LOG", nargs="+",
        help="a MAVLink .tlog or a PX4 .ulg; or the .tlogs of one flight's companion "
        "computers (fly --vehicle), read together: merged by time, vehicles by system id",
    )  # fmt: skip
    p.add_argument(
        "--mission",
        metavar="MISSION",
        help=f"the mission flown (names, frame, slots; {MISSION_HELP}); its system ids must "
        "be the log's",
    )
    p.add_argument("--plot", metavar="FILE.png", help="paths, clearance, separation, ... plot")
    p.add_argument(
        "--replan", action="store_true", help="re-run the planner and compare with the setpoints"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --replan: also re-plan with this override (e.g. planner.k_obs=20)",
    )
    p.add_argument(
        "--stream",
        metavar="URL",
        help="re-send the log as live MAVLink to URL: udpout:HOST:PORT (e.g. QGroundControl "
        "at udpout:127.0.0.1:14550), udpin:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT",
    )
    p.add_argument(
        "--speed", type=float, default=None, metavar="K", help="--stream at K × real time (1)"
    )
    p.add_argument("--csv", metavar="DIR", help="write one CSV per vehicle into DIR")
    p.add_argument(
        "--wide",
        action="store_true",
        help="one table with every figure (about 150 columns) instead of two that fit 80",
    )
    p.set_defaults(handler=run)
    return p
