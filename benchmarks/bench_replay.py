"""Replay summary of a 1-hour, 6-vehicle flight log vs a bare pymavlink pass over it.

Generates, into a temporary directory, the .tlog ``apf-mav fly`` would write for the
shipped formation flying circles for an hour: every vehicle's telemetry at PX4's default
stream rates (HEARTBEAT 1 Hz, SYS_STATUS 1 Hz, EXTENDED_SYS_STATE 5 Hz, HOME_POSITION
0.5 Hz, GLOBAL_POSITION_INT / LOCAL_POSITION_NED / ATTITUDE 10 Hz, BATTERY_STATUS 0.5 Hz,
ALTITUDE 1 Hz) and the controller's 20 Hz ticks (a SET_POSITION_TARGET_LOCAL_NED and a
DEBUG_VECT per vehicle, two NAMED_VALUE_FLOATs, a HEARTBEAT a second). Then it times, in
this one process:

* baseline: ``mavutil.mavlink_connection(path)`` and ``recv_match()`` until None;
* replay: ``read_log`` + ``summarise`` with the mission (everything the summary table shows).

and prints both and their ratio (target: replay ≤ 1.5 × baseline).

    .venv/bin/python benchmarks/bench_replay.py [--minutes 60]
"""

from __future__ import annotations

import argparse
import math
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.logs.reader import read_log
from apf_mav.logs.replay import summarise
from apf_mav.mission import Mission

MISSION = Path(__file__).resolve().parent.parent / "missions" / "formation.yaml"
T0_USEC = 1_700_000_000_000_000
CONTROLLER = 245
#: (message, Hz) of each vehicle's streams: PX4's defaults on a normal link.
RATES = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 5.0,
    "HOME_POSITION": 0.5,
    "GLOBAL_POSITION_INT": 10.0,
    "LOCAL_POSITION_NED": 10.0,
    "ATTITUDE": 10.0,
    "BATTERY_STATUS": 0.5,
    "ALTITUDE": 1.0,
}
TICK_HZ = 20.0


def generate(path: Path, mission: Mission, seconds: float) -> int:
    """Write the log; returns the number of records."""
    origin = mission.origin
    assert origin is not None
    o = (origin.lat, origin.lon, origin.alt)
    n = len(mission.vehicles)
    enc = {
        v.system_id: mavlink.MAVLink(None, srcSystem=v.system_id, srcComponent=1)
        for v in mission.vehicles
    }
    ctl = mavlink.MAVLink(None, srcSystem=CONTROLLER, srcComponent=191)
    starts = mission.starts
    # Every due time of every stream and tick, merged in time order.
    events: list[tuple[float, int, str]] = []
    for k, v in enumerate(mission.vehicles):
        for name, hz in RATES.items():
            phase = (k * 0.013 + len(name) * 0.001) % (1.0 / hz)
            for t in np.arange(phase, seconds, 1.0 / hz):
                events.append((float(t), v.system_id, name))
    for t in np.arange(0.0, seconds, 1.0 / TICK_HZ):
        events.append((float(t), CONTROLLER, "TICK"))
    events.sort()
    home_geo = {
        v.system_id: pymap3d.enu2geodetic(v.home_xy[0], v.home_xy[1], 0.0, *o)
        for v in mission.vehicles
    }
    omega = 2 * math.pi / 120.0  # a 20 m circle every two minutes
    out = bytearray()
    pack = struct.Struct(">Q").pack

    def put(t: float, msg: Any, mav: Any) -> None:
        out.extend(pack(T0_USEC + int(t * 1e6)))
        out.extend(msg.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF

    def state(k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        c = starts[k] + np.array([20.0, 20.0, 0.0])
        a = omega * t
        pos = c + 20.0 * np.array([math.cos(a), math.sin(a), 0.0])
        vel = 20.0 * omega * np.array([-math.sin(a), math.cos(a), 0.0])
        return pos, vel

    index = {v.system_id: k for k, v in enumerate(mission.vehicles)}
    records = 0
    with path.open("wb") as fh:
        for t, sid, name in events:
            boot = int(t * 1000) & 0xFFFFFFFF
            if sid == CONTROLLER:
                for k, v in enumerate(mission.vehicles):
                    _, vel = state(k, t)
                    put(t, ctl.set_position_target_local_ned_encode(
                        boot, v.system_id, 1, 1, 0x9C7, 0, 0, 0,
                        vel[1], vel[0], -vel[2], 0, 0, 0, 0, 0,
                    ), ctl)  # fmt: skip
                    put(t, ctl.debug_vect_encode(f"apf{v.system_id}".encode(), int(t * 1e6),
                                                 10.0, 0.0, 1.0), ctl)  # fmt: skip
                put(t, ctl.named_value_float_encode(boot, b"min_sep", 2.5), ctl)
                put(t, ctl.named_value_float_encode(boot, b"form_err", 0.3), ctl)
                records += 2 * n + 2
                if int(t * TICK_HZ) % int(TICK_HZ) == 0:
                    put(t, ctl.heartbeat_encode(18, 8, 0, 0, 4), ctl)
                    records += 1
            else:
                mav = enc[sid]
                k = index[sid]
                pos, vel = state(k, t)
                if name in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
                    if name == "GLOBAL_POSITION_INT":
                        lat, lon, alt = pymap3d.enu2geodetic(pos[0], pos[1], pos[2], *o)
                        msg = mav.global_position_int_encode(
                            boot, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3),
                            round(pos[2] * 1e3), round(vel[1] * 100), round(vel[0] * 100),
                            round(-vel[2] * 100), 0,
                        )  # fmt: skip
                    else:
                        msg = mav.local_position_ned_encode(
                            boot, pos[1], pos[0], -pos[2], vel[1], vel[0], -vel[2]
                        )
                elif name == "HEARTBEAT":
                    msg = mav.heartbeat_encode(2, 12, 129 | 128, 6 << 16, 4)
                elif name == "SYS_STATUS":
                    msg = mav.sys_status_encode(0, 0, 0, 500, 15000, 1500, 80, 0, 0, 0, 0, 0, 0)
                elif name == "EXTENDED_SYS_STATE":
                    msg = mav.extended_sys_state_encode(0, 2)
                elif name == "HOME_POSITION":
                    la, lo, al = home_geo[sid]
                    msg = mav.home_position_encode(
                        round(la * 1e7), round(lo * 1e7), round(al * 1e3), 0, 0, 0,
                        [1, 0, 0, 0], 0, 0, 0, int(t * 1e6),
                    )  # fmt: skip
                elif name == "ATTITUDE":
                    msg = mav.attitude_encode(boot, 0.01, -0.02, omega * t, 0, 0, omega)
                elif name == "BATTERY_STATUS":
                    msg = mav.battery_status_encode(
                        0, 0, 1, 2500, [4000] * 4 + [65535] * 6, 1500, -1, -1, 80
                    )
                else:
                    msg = mav.altitude_encode(int(t * 1e6), 500, 500, pos[2], pos[2], 0, pos[2])
                put(t, msg, mav)
                records += 1
            if len(out) > 1 << 20:
                fh.write(out)
                out.clear()
        fh.write(out)
    return records


def bare_pass(path: Path) -> int:
    conn = mavutil.mavlink_connection(str(path))
    count = 0
    try:
        while conn.recv_match() is not None:
            count += 1
    finally:
        conn.close()
    return count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="log length (default 60)")
    args = ap.parse_args()
    mission = Mission.from_yaml(MISSION)
    assert mission.origin is not None
    origin = (mission.origin.lat, mission.origin.lon, mission.origin.alt)
    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        path = Path(tmp) / "hour.tlog"
        started = time.perf_counter()
        records = generate(path, mission, args.minutes * 60.0)
        size = path.stat().st_size
        print(
            f"generated {records} records ({size / 1e6:.1f} MB), {len(mission.vehicles)} "
            f"vehicles, {args.minutes:g} min, in {time.perf_counter() - started:.1f} s"
        )
        started = time.perf_counter()
        count = bare_pass(path)
        baseline = time.perf_counter() - started
        print(f"bare pymavlink recv_match pass: {baseline:7.2f} s ({count} messages)")
        started = time.perf_counter()
        log = read_log(path, origin=origin)
        summary = summarise(log, mission)
        replay = time.perf_counter() - started
        print(
            f"replay read + summary:          {replay:7.2f} s ({log.records} records, "
            f"{log.skipped} skipped; outcome {summary.outcome})"
        )
        print(f"ratio replay / pymavlink: {replay / baseline:.3f} (target <= 1.5)")


if __name__ == "__main__":
    main()
