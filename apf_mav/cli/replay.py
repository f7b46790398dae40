"""``apf-mav replay LOG``: measure, plot, re-plan, export and re-stream a recorded flight."""

from __future__ import annotations

import argparse
import math
from typing import Any

from rich.console import Console
from rich.table import Table

from apf_mav.cli.common import escape
from apf_mav.errors import UsageError
from apf_mav.logs.export import stream, write_csv
from apf_mav.logs.reader import read_log
from apf_mav.logs.replan import replan
from apf_mav.logs.replay import ReplaySummary, summarise
from apf_mav.logs.series import TelemetryLog
from apf_mav.mission import Mission, parse_override

__all__ = ["add_parser", "print_summary", "run"]


def _m(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.2f}"


def print_summary(out: Console, log: TelemetryLog, s: ReplaySummary, name: str) -> None:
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
        fe = v.formation_error
        table.add_row(
            f"{escape(v.id)} ({v.system_id})",
            f"{v.flight_time:.1f}",
            f"{v.path_length:.2f}",
            f"{v.max_speed:.2f}",
            "\n".join(f"{k} {_m(x)}" for k, x in v.clearance.items()) or "—",
            "\n".join(f"{escape(k)} {_m(x)}" for k, x in v.separation.items()) or "—",
            "—" if fe is None else f"{fe[0]:.2f} / {fe[1]:.2f} / {fe[2]:.2f}",
            "\n".join(f"{escape(k)} {x:.1f}" for k, x in v.modes.items()) or "—",
        )
    out.print(table)
    if s.missing:
        out.print(f"[yellow]not in the log: {escape(', '.join(s.missing))}[/]")
    colour = {"reached": "green", "collided": "red"}.get(s.outcome or "", "yellow")
    outcome = s.outcome or "unknown"
    out.print(f"outcome: [{colour}]{outcome}[/] — {escape(s.detail)}")
    if s.window is not None:
        out.print(f"formation error measured from t = {s.window[0]:.1f} s to {s.window[1]:.1f} s")
    if s.reported is not None:
        out.print(f"the flight reported: {escape(s.reported)}")


def run(args: argparse.Namespace, out: Console) -> int:
    if args.set and not args.replan:
        raise UsageError("--set only changes what --replan computes: add --replan")
    if args.replan and not args.mission:
        raise UsageError("--replan needs --mission (the planner to run)")
    mission = Mission.from_yaml(args.mission) if args.mission else None
    origin = None
    if mission is not None and mission.origin is not None:
        o = mission.origin
        origin = (o.lat, o.lon, o.alt)
    log = read_log(args.log, origin=origin)
    summary = summarise(log, mission)
    print_summary(out, log, summary, mission.name if mission is not None else "")
    if args.replan:
        assert mission is not None
        runs = [("recorded mission", mission)]
        if args.set:
            overrides = dict(parse_override(s) for s in args.set)
            runs.append((", ".join(args.set), mission.with_overrides(overrides)))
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
        out.print(f"streaming to {escape(args.stream)} at ×{args.speed:g} ...")
        sent = stream(log, args.stream, args.speed)
        out.print(f"{sent} packets sent")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``replay`` verb to the ``apf-mav`` parser's subparsers."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay", help="summarise, plot, re-plan, export or re-stream a .tlog / .ulg"
    )
    p.add_argument("log", metavar="LOG", help="a MAVLink .tlog or a PX4 .ulg")
    p.add_argument("--mission", metavar="FILE", help="the mission flown (names, frame, slots)")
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
    p.add_argument("--stream", metavar="URL", help="re-send the log as live MAVLink to URL")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="K", help="--stream at K × real time"
    )
    p.add_argument("--csv", metavar="DIR", help="write one CSV per vehicle into DIR")
    p.set_defaults(handler=run)
    return p
