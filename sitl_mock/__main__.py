"""``python -m sitl_mock``: run a mock fleet (PX4 and/or ArduCopter) until SIGINT/SIGTERM.

Prints ``sitl_mock ready: ...`` on stdout once every vehicle is ready. Stopped by SIGINT or
SIGTERM (or by itself after ``--duration``), it shuts its vehicles down, closes the
``--tlog``, prints a short table of how each vehicle ended on stdout (system id, autopilot,
mode, armed, landed state, referee contacts, distance flown, battery) and exits 130 on
SIGINT, 143 on SIGTERM, 0 after ``--duration``. ``--summary FILE`` writes the full exit
summary (JSON: per vehicle its link counters, contacts, final position...) to FILE.

``--autopilot ardupilot`` makes every vehicle an ArduCopter, ``--autopilot 2=ardupilot`` only
system 2. A bad mission file, flag or fault spec is one line on stderr and exit code 1; a bad
mission says ``FILE:LINE: field.path: problem``, as apf-mav does.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from collections.abc import Sequence
from dataclasses import replace
from types import FrameType
from typing import Any

from sitl_mock.autopilot import Autopilot
from sitl_mock.faults import FaultSpecError, VehicleFaults, parse_window
from sitl_mock.fleet import Fleet
from sitl_mock.mission import MissionError, MockMission, default_layout, load_mission
from sitl_mock.px4 import PX4
from sitl_mock.vehicle import AUTOPILOTS, VehicleConfig, autopilot_named

__all__ = ["EXIT_SIGNAL", "main", "summary_table"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sitl_mock",
        description="A MAVLink mock fleet (PX4 or ArduCopter rules): vehicle s sends to "
        "127.0.0.1:P+s-1.",
    )
    p.add_argument("--count", type=int, help="number of vehicles (system ids 1..N)")
    p.add_argument("--base-port", type=int, default=14540, help="P (default 14540, as PX4 SITL)")
    p.add_argument("--mission", help="mission YAML: system ids, homes, obstacles")
    p.add_argument("--tlog", help="record every packet sent and received to this .tlog")
    p.add_argument("--summary", metavar="FILE", help="write the full exit summary (JSON) to FILE")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.add_argument("--fast", action="store_true", help="sped-up vehicles (quick climbs, landings)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random number generator")
    p.add_argument("--noise", type=float, default=0.0, help="position noise std dev, m")
    p.add_argument("--wind", metavar="N,E,D", help="steady wind, m/s NED")
    p.add_argument("--ready-delay", type=float, help="s until the vehicles can arm and fly")
    p.add_argument(
        "--autopilot",
        action="append",
        default=[],
        metavar="[SYSID=]NAME",
        help=f"the firmware's rules: {', '.join(AUTOPILOTS)} (default px4); for all vehicles, "
        "or SYSID=NAME for one",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set an autopilot parameter (on every vehicle whose firmware has it)",
    )
    f = p.add_argument_group("faults (SYSID is a system id; times are s since start)")
    f.add_argument("--link-loss", action="append", default=[], metavar="SYSID:T1:T2")
    f.add_argument(
        "--drop-prob",
        action="append",
        default=[],
        metavar="[SYSID:]P",
        help="packet loss probability, both ways (all vehicles without SYSID)",
    )
    f.add_argument("--deny-arming", action="append", type=int, default=[], metavar="SYSID")
    f.add_argument("--reject-offboard", action="append", type=int, default=[], metavar="SYSID")
    f.add_argument("--gps-loss", action="append", default=[], metavar="SYSID:T1[:T2]")
    f.add_argument("--battery-low", action="append", default=[], metavar="SYSID[:T]")
    f.add_argument("--battery-critical", action="append", default=[], metavar="SYSID[:T]")
    f.add_argument("--never-healthy", action="append", type=int, default=[], metavar="SYSID")
    return p


def _sysid_and_rest(spec: str) -> tuple[int, str]:
    head, _, rest = spec.partition(":")
    try:
        return int(head), rest
    except ValueError as e:
        raise FaultSpecError(spec, "expected SYSID first") from e


def _faults(a: argparse.Namespace, ids: Sequence[int]) -> dict[int, VehicleFaults]:
    out = {s: VehicleFaults(seed=a.seed * 1000 + s) for s in ids}

    def get(spec: str, sid: int) -> VehicleFaults:
        if sid not in out:
            raise FaultSpecError(spec, f"no vehicle with system id {sid}")
        return out[sid]

    for spec in a.link_loss:
        sid, rest = _sysid_and_rest(spec)
        get(spec, sid).link_loss.append(parse_window(rest))
    for spec in a.gps_loss:
        sid, rest = _sysid_and_rest(spec)
        get(spec, sid).gps_loss.append(parse_window(rest))
    for spec in a.drop_prob:
        targets, prob = (ids, spec) if ":" not in spec else ([_sysid_and_rest(spec)[0]], "")
        if ":" in spec:
            prob = spec.split(":", 1)[1]
        try:
            pr = float(prob)
        except ValueError as e:
            raise FaultSpecError(spec, "expected a probability") from e
        if not 0.0 <= pr <= 1.0:
            raise FaultSpecError(spec, "probability must be in [0, 1]")
        for sid in targets:
            get(spec, sid).drop_probability = pr
    for name in ("battery_low", "battery_critical"):
        for spec in getattr(a, name):
            sid, rest = _sysid_and_rest(spec)
            try:
                t = float(rest) if rest else 0.0
            except ValueError as e:
                raise FaultSpecError(spec, "expected SYSID[:T]") from e
            setattr(get(spec, sid), f"{name}_at", t)
    for sid in a.deny_arming:
        get(str(sid), sid).deny_arming = True
    for sid in a.reject_offboard:
        get(str(sid), sid).reject_offboard = True
    for sid in a.never_healthy:
        get(str(sid), sid).never_healthy = True
    return out


def _autopilots(a: argparse.Namespace, ids: Sequence[int]) -> dict[int, type[Autopilot]]:
    """The flavour of every vehicle: ``--autopilot NAME`` for all, ``SYSID=NAME`` for one."""
    out: dict[int, type[Autopilot]] = dict.fromkeys(ids, PX4)
    for spec in a.autopilot:
        head, sep, name = spec.rpartition("=")
        try:
            flavour = autopilot_named(name)
        except ValueError as e:
            raise FaultSpecError(spec, str(e)) from e
        if not sep:
            out = dict.fromkeys(ids, flavour)
            continue
        try:
            sid = int(head)
        except ValueError as e:
            raise FaultSpecError(spec, "expected SYSID=NAME") from e
        if sid not in out:
            raise FaultSpecError(spec, f"no vehicle with system id {sid}")
        out[sid] = flavour
    return out


def _configs(a: argparse.Namespace, ids: Sequence[int]) -> dict[int, VehicleConfig]:
    """Every vehicle's config: its flavour (fast or not), then the flags."""
    flavours = _autopilots(a, ids)
    known = {name for f in set(flavours.values()) for name in f.param_defaults}
    params: dict[str, float] = {}
    for spec in a.param:
        name, sep, value = spec.partition("=")
        if not sep or name not in known:
            raise FaultSpecError(spec, f"expected NAME=VALUE with NAME in {sorted(known)}")
        try:
            params[name] = float(value)
        except ValueError as e:
            raise FaultSpecError(spec, "value must be a number") from e
    wind: tuple[float, float, float] | None = None
    if a.wind:
        try:
            wn, we, wd = (float(x) for x in a.wind.split(","))
        except ValueError as err:
            raise FaultSpecError(a.wind, "expected --wind N,E,D") from err
        wind = (wn, we, wd)
    out: dict[int, VehicleConfig] = {}
    for sid, flavour in flavours.items():
        base = VehicleConfig.fast_for(flavour) if a.fast else VehicleConfig(autopilot=flavour)
        airframe = base.airframe or flavour.default_airframe
        if wind is not None:
            airframe = replace(airframe, wind_ned=wind, wind_susceptibility=0.1)
        mine = {k: v for k, v in params.items() if k in flavour.param_defaults}
        out[sid] = replace(
            base,
            airframe=airframe,
            params={**base.params, **mine},
            ready_delay=base.ready_delay if a.ready_delay is None else a.ready_delay,
            position_noise=a.noise,
            seed=a.seed,
        )
    return out


#: Exit codes of a fleet stopped by a signal (128 + its number, as a shell reports them).
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}


def summary_table(summary: dict[str, Any], why: str = "") -> list[str]:
    """The exit summary as a few lines of at most 80 columns: a headline, then one row per
    vehicle."""
    vehicles = summary["vehicles"]
    contacts = summary["collisions"]
    errors = len(summary["errors"])
    head = f"sitl_mock stopped{f' ({why})' if why else ''} after {summary['duration_s']:.1f} s: "
    head += f"{len(vehicles)} vehicle{'' if len(vehicles) == 1 else 's'}, "
    head += f"{contacts} contact{'' if contacts == 1 else 's'}, "
    head += f"{errors} error{'' if errors == 1 else 's'}"
    rows = [
        head,
        f"{'sysid':>5}  {'autopilot':<9}  {'mode':<13}  {'armed':<5}  {'landed':<9}  "
        f"{'contacts':>8}  {'dist m':>7}  {'battery':>7}",
    ]
    for v in vehicles:
        landed = str(v["landed_state"]).lower().replace("_", " ")
        rows.append(
            f"{v['system_id']:>5}  {v.get('autopilot', '?'):<9}  "
            f"{str(v.get('autopilot_mode', v['final_mode']))[:13]:<13}  "
            f"{'yes' if v['armed'] else 'no':<5}  {landed[:9]:<9}  {v['collisions']:>8}  "
            f"{v['distance_m']:>7.1f}  {v.get('battery', 0.0):>7.0%}"
        )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    stopped_by: list[int] = []  # the signal that stopped the fleet
    fleet: Fleet | None = None

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if not stopped_by:
            stopped_by.append(signum)
        if fleet is not None:
            fleet.request_stop()

    # Before the fleet is built, so that an early Ctrl-C is a clean stop too.
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        mission: MockMission
        if a.mission:
            mission = load_mission(a.mission)
            if a.count is not None and a.count != len(mission.vehicles):
                raise MissionError(
                    f"--count {a.count} but the mission has {len(mission.vehicles)} vehicles",
                    file=a.mission,
                    path="vehicles",
                )
        else:
            mission = default_layout(a.count if a.count is not None else 1)
        ids = [v.system_id for v in mission.vehicles]
        faults = _faults(a, ids)
        configs = _configs(a, ids)
        fleet = Fleet(mission, a.base_port, config=configs, faults=faults, tlog=a.tlog)
    except (MissionError, FaultSpecError, ValueError, OSError) as e:
        print(f"sitl_mock: error: {e}", file=sys.stderr)
        return 1
    if stopped_by:
        fleet.request_stop()

    def on_ready(f: Fleet) -> None:
        top = a.base_port + max(ids) - 1
        unhealthy = [v.system_id for v in f.vehicles if v.never_healthy]
        extra = f", never healthy: {unhealthy}" if unhealthy else ""
        kinds = sorted({v.autopilot.name for v in f.vehicles})
        extra += f", autopilot {'/'.join(kinds)}"
        print(
            f"sitl_mock ready: {len(ids)} vehicles, system ids {ids[0]}..{ids[-1]}, "
            f"udpin://127.0.0.1:{a.base_port}..{top}{extra}",
            flush=True,
        )

    if a.duration is not None and math.isfinite(a.duration):
        signal.signal(signal.SIGALRM, on_signal)
        signal.setitimer(signal.ITIMER_REAL, a.duration)
    try:
        fleet.run(on_ready)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        summary = fleet.summary()
        fleet.close()  # every socket, and the tlog flushed and closed
    code = EXIT_SIGNAL.get(signal.Signals(stopped_by[0]), 0) if stopped_by else 0
    why = signal.Signals(stopped_by[0]).name if code else ""
    if a.summary:
        try:
            with open(a.summary, "w", encoding="utf-8") as fh:
                fh.write(json.dumps(summary, indent=2) + "\n")
        except OSError as e:
            print(f"sitl_mock: error: --summary {a.summary}: {e.strerror or e}", file=sys.stderr)
            code = code or 1
    print("\n".join(summary_table(summary, why)), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
