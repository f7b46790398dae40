"""``python -m sitl_mock``: run a mock PX4 fleet until SIGINT/SIGTERM.

Prints ``sitl_mock ready: ...`` on stdout once every vehicle is ready, and the exit summary
(JSON) on stdout when stopped; ``--summary FILE`` also writes it to FILE.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from collections.abc import Sequence
from types import FrameType

from sitl_mock.dynamics import AirframeParams
from sitl_mock.faults import FaultSpecError, VehicleFaults, parse_window
from sitl_mock.fleet import Fleet
from sitl_mock.mission import MissionError, MockMission, default_layout, load_mission
from sitl_mock.vehicle import VehicleConfig

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sitl_mock",
        description="A PX4-flavoured MAVLink mock fleet: vehicle s sends to 127.0.0.1:P+s-1.",
    )
    p.add_argument("--count", type=int, help="number of vehicles (system ids 1..N)")
    p.add_argument("--base-port", type=int, default=14540, help="P (default 14540, as PX4 SITL)")
    p.add_argument("--mission", help="mission YAML: system ids, homes, obstacles")
    p.add_argument("--tlog", help="record every packet sent and received to this .tlog")
    p.add_argument("--summary", help="also write the exit summary JSON to this file")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.add_argument("--fast", action="store_true", help="sped-up vehicles (quick climbs, landings)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random number generator")
    p.add_argument("--noise", type=float, default=0.0, help="position noise std dev, m")
    p.add_argument("--wind", metavar="N,E,D", help="steady wind, m/s NED")
    p.add_argument("--ready-delay", type=float, help="s until the estimator reports healthy")
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="set a PX4 parameter"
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


def _config(a: argparse.Namespace) -> VehicleConfig:
    base = VehicleConfig.fast() if a.fast else VehicleConfig()
    known = base.autopilot.param_defaults
    params: dict[str, float] = {}
    for spec in a.param:
        name, sep, value = spec.partition("=")
        if not sep or name not in known:
            raise FaultSpecError(spec, f"expected NAME=VALUE with NAME in {sorted(known)}")
        try:
            params[name] = float(value)
        except ValueError as e:
            raise FaultSpecError(spec, "value must be a number") from e
    airframe = base.airframe
    if a.wind:
        try:
            wn, we, wd = (float(x) for x in a.wind.split(","))
        except ValueError as err:
            raise FaultSpecError(a.wind, "expected --wind N,E,D") from err
        airframe = AirframeParams(
            **{**airframe.__dict__, "wind_ned": (wn, we, wd), "wind_susceptibility": 0.1}
        )
    return VehicleConfig(
        airframe=airframe,
        params={**base.params, **params},
        ready_delay=base.ready_delay if a.ready_delay is None else a.ready_delay,
        position_noise=a.noise,
        seed=a.seed,
        autopilot=base.autopilot,
    )


def main(argv: Sequence[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    try:
        mission: MockMission
        if a.mission:
            mission = load_mission(a.mission)
            if a.count is not None and a.count != len(mission.vehicles):
                raise MissionError(
                    a.mission, "vehicles", f"--count {a.count} but {len(mission.vehicles)} vehicles"
                )
        else:
            mission = default_layout(a.count if a.count is not None else 1)
        ids = [v.system_id for v in mission.vehicles]
        faults = _faults(a, ids)
        fleet = Fleet(mission, a.base_port, config=_config(a), faults=faults, tlog=a.tlog)
    except (MissionError, FaultSpecError, ValueError, OSError) as e:
        print(f"sitl_mock: error: {e}", file=sys.stderr)
        return 1

    def on_signal(signum: int, frame: FrameType | None) -> None:
        fleet.request_stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    def on_ready(f: Fleet) -> None:
        top = a.base_port + max(ids) - 1
        unhealthy = [v.system_id for v in f.vehicles if v.never_healthy]
        extra = f", never healthy: {unhealthy}" if unhealthy else ""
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
        summary = fleet.summary()
        fleet.close()
    text = json.dumps(summary, indent=2)
    if a.summary:
        with open(a.summary, "w") as fh:
            fh.write(text + "\n")
    print(text, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
