"""``apf-mav fly MISSION``: fly a mission on mock vehicles, SITL or airframes, with a live
view and a summary; ``--mock`` starts the mock fleet (``python -m sitl_mock``) as a
subprocess, so its CPU never disturbs the control loop."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from typing import Any

from rich.console import Console

from apf_mav.cli.common import MISSION_HELP, check_directory, console, escape, float_in
from apf_mav.cli.live import LiveView, print_summary
from apf_mav.errors import FlightError, UsageError
from apf_mav.flight import EXIT_ERROR, EXIT_OK, FlightResult, check_realtime, fly
from apf_mav.mission import Mission, check_flyable
from apf_mav.mission.shipped import resolve
from apf_mav.onboard.bus import check_bus
from apf_mav.onboard.fly import fly_onboard, vehicle_index
from sitl_mock.ports import MockFleetError
from sitl_mock.process import MockFleetProcess

__all__ = ["add_parser", "run"]

#: Python's GIL switch interval while flying (s; the default is 5 ms). MAVSDK's callback
#: threads parse every vehicle's telemetry in Python; with the default a tick waiting for
#: the GIL behind a burst of 50 vehicles' positions waits up to 5 ms more.
GIL_SWITCH_INTERVAL_S = 0.001
#: The peer bus's default port (none is assigned; clear of MAVLink's 14540-14580 and 14550).
PEER_BUS_PORT = 14600


def add_parser(sub: Any) -> None:
    """``apf-mav fly MISSION [--mock] [--connect ID=URL ...] [--log DIR] [--rate HZ]``."""
    p = sub.add_parser(
        "fly",
        help="fly a mission: mock vehicles, PX4 or ArduPilot SITL, or airframes",
        description="Fly a mission over MAVLink: preflight, arm, take off, form up, the "
        "mission, then on_arrival. Vehicles whose connection is 'mock' (or all, with --mock) "
        "are mock vehicles started for the flight. Every way out of the flight leaves each "
        "vehicle landed or holding; Ctrl-C holds, then runs on_abort (a second one leaves "
        "them holding at once).",
    )
    p.add_argument(
        "mission",
        metavar="MISSION",
        nargs="?",
        default="demo",
        help=f"{MISSION_HELP}; without one, the shipped demo formation on mock vehicles",
    )
    p.add_argument(
        "--mock", action="store_true", help="fly mock vehicles (python -m sitl_mock) whatever "
        "the mission's connections say",
    )  # fmt: skip
    p.add_argument(
        "--mock-fast", action="store_true", help="sped-up mock vehicles (quick climbs, landings)"
    )
    p.add_argument(
        "--connect", action="append", default=[], metavar="ID=URL",
        help="override a vehicle's connection (its id or system id), e.g. leader=udpin://...",
    )  # fmt: skip
    p.add_argument("--log", metavar="DIR", default="logs", help="where the .tlog goes (logs/)")
    p.add_argument(
        "--rate", type=float_in(0.0, 100.0, " Hz"), metavar="HZ", help="override flight.rate_hz"
    )
    p.add_argument(
        "--vehicle", metavar="ID", help="fly only this vehicle (its id or system id), on its "
        "own companion computer: its own autopilot only, the others heard over --peers",
    )  # fmt: skip
    p.add_argument(
        "--peers", nargs="+", default=[], metavar="URL",
        help="with --vehicle: where the peer bus publishes (udpout://HOST:PORT each, or one "
        "udpbcast://BROADCAST:PORT)",
    )  # fmt: skip
    p.add_argument(
        "--bus", metavar="URL", default=f"udpin://0.0.0.0:{PEER_BUS_PORT}",
        help=f"with --vehicle: where the peer bus listens (udpin://0.0.0.0:{PEER_BUS_PORT})",
    )  # fmt: skip
    p.add_argument(
        "--realtime-priority", type=int, metavar="N", help="run the control loop SCHED_FIFO at "
        "priority N, the watchdog at N + 1 (Linux; needs CAP_SYS_NICE or `ulimit -r`): no "
        "waiting for a core when a tick is due",
    )  # fmt: skip
    p.add_argument(
        "--no-live",
        action="store_true",
        help="no live view: a progress line every few seconds, and the summary",
    )
    p.set_defaults(handler=run)


def _connections(mission: Mission, args: argparse.Namespace) -> dict[int, str]:
    """system id -> URL or "mock"."""
    out = {v.system_id: ("mock" if args.mock else v.connection) for v in mission.vehicles}
    by_name = {v.id: v.system_id for v in mission.vehicles}
    for spec in args.connect:
        key, sep, url = spec.partition("=")
        sid = by_name.get(key)
        if sid is None and key.isdigit() and int(key) in out:
            sid = int(key)
        if not sep or sid is None or "://" not in url:
            raise UsageError(f"--connect {spec!r}: expected ID=URL with ID a vehicle id")
        out[sid] = url
    return out


def _onboard(mission: Mission, args: argparse.Namespace, conns: dict[int, str]) -> int | None:
    """The mission index of the vehicle this companion flies (``--vehicle``), or None."""
    if args.vehicle is None:
        return None
    own = vehicle_index(mission, args.vehicle)
    v = mission.vehicles[own]
    if conns[v.system_id] == "mock":
        raise UsageError(
            f"--vehicle {args.vehicle}: its connection is 'mock'; start the fleet "
            f"(python -m sitl_mock --mission ...) and give --connect {v.id}=URL"
        )
    if not args.peers:
        raise UsageError("--vehicle: the peer bus needs --peers URL ... (udpout:// or udpbcast://)")
    check_bus(args.bus, args.peers)  # before connecting: a typo is one line at once
    return own


def run(args: argparse.Namespace, out: Console) -> int:
    path = resolve(args.mission)
    mission = Mission.from_yaml(path)
    check_flyable(mission)
    check_directory(args.log, "--log")
    if args.realtime_priority is not None:
        check_realtime(args.realtime_priority)
    conns = _connections(mission, args)
    onboard = _onboard(mission, args, conns)
    if onboard is not None:
        conns = {mission.vehicles[onboard].system_id: conns[mission.vehicles[onboard].system_id]}
    elif args.peers:
        raise UsageError("--peers: only with --vehicle (one companion computer per vehicle)")
    mock: MockFleetProcess | None = None
    if any(c == "mock" for c in conns.values()):
        try:
            # Its own session: a Ctrl-C meant for the flight does not stop the vehicles.
            mock = MockFleetProcess.start(
                mission=path, fast=args.mock_fast, new_session=True
            )
        except MockFleetError as exc:
            raise FlightError(f"mock fleet: {exc}") from None
        out.print(f"mock fleet: {len(conns)} vehicle(s) on udpin://127.0.0.1:{mock.base_port}..")
        conns = {s: (mock.url(s) if c == "mock" else c) for s, c in conns.items()}
    urls = [conns[v.system_id] for v in mission.vehicles if v.system_id in conns]
    live = LiveView(out, live=not args.no_live)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, GIL_SWITCH_INTERVAL_S))
    try:
        with live:
            options: dict[str, Any] = dict(
                rate_hz=args.rate, log_dir=args.log, view=live.update, handle_signals=True,
                realtime_priority=args.realtime_priority,
            )
            if onboard is None:
                result = asyncio.run(fly(mission, urls, **options))
            else:
                result = asyncio.run(
                    fly_onboard(
                        mission, onboard, urls[0], listen=args.bus, peers=args.peers, **options
                    )
                )
    finally:
        sys.setswitchinterval(switch)
        summary = mock.stop(missing_ok=True) if mock is not None else None
    if summary is not None and result.tlog is not None:
        result.tlog.with_suffix(".mock.json").write_text(json.dumps(summary, indent=1))
    print_summary(out, result, summary)
    code = result.exit_code
    if result.outcome == "interrupted":
        console(stderr=True).print(f"[yellow]{escape(interrupted_line(result))}[/]")
    elif result.exit_code != EXIT_OK:
        console(stderr=True).print(f"[red]error:[/] {result.outcome}: {escape(result.detail)}")
    contacts = referee_contacts(summary)
    if contacts:
        # The mock's referee is independent of the planner: a contact it saw means the flight
        # touched something, whatever the controller believes.
        console(stderr=True).print(f"[red]error:[/] mock referee: {escape(contacts)}")
        code = code if code != EXIT_OK else EXIT_ERROR
    return code


def interrupted_line(result: FlightResult) -> str:
    """One line for a flight cut short by a signal: which vehicles are down, which were left
    holding and why, and what to do about those."""
    down = [v for v, end in zip(result.ids, result.final_states, strict=True) if not end.in_air]
    up = [
        (v, end) for v, end in zip(result.ids, result.final_states, strict=True) if end.in_air
    ]
    parts: list[str] = []
    if down:
        parts.append(f"landed {', '.join(down)}")
    if up:
        held = "; ".join(
            f"{v} {end.doing} ({result.held.get(v, 'a second signal')})" for v, end in up
        )
        parts.append(
            f"left in the air: {held} — take them over from a ground station or RC, or fly "
            "the mission again"
        )
    return f"{result.detail}: {'; '.join(parts) or 'nobody was in the air'}"


def referee_contacts(summary: dict[str, Any] | None) -> str:
    """One line naming the referee's contacts and internal errors, or '' for a clean run."""
    if not summary:
        return ""
    parts = [
        f"system {c.get('system_id')} touched {c.get('other')} "
        f"({float(c.get('distance', float('nan'))):.3f} m) at t = {float(c.get('time', 0)):.1f} s"
        for v in summary.get("vehicles", [])
        for c in v.get("contacts", [])
    ]
    parts += [f"mock error: {e}" for e in summary.get("errors", [])]
    if not parts:
        return ""
    shown = "; ".join(parts[:3]) + (f"; … {len(parts) - 3} more" if len(parts) > 3 else "")
    return f"{len(parts)} problem(s): {shown}"
