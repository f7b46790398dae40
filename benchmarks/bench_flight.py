"""The control loop under load: 6, 20 and 50 mock vehicles at 20 Hz and 50 Hz.

    python benchmarks/bench_flight.py [--sizes 6,20,50] [--rates 20,50] [--seconds 15]
                                      [--realtime-priority N]

Each run flies a generated formation (a leader and a grid of followers 3 m apart, no
obstacles, a goal ``seconds`` × cruise ahead, on_arrival hold) on ``python -m sitl_mock
--fast`` in another process, through the real MAVSDK over UDP loopback, and reports over
the ticking phases (form-up and mission):

- setpoints handed to MAVSDK per vehicle per second (controller side), and SET_POSITION_TARGET
  received by the mock per vehicle per second (from the mock's own .tlog), with MAVSDK's own
  20 Hz re-sends counted apart as received − sent;
- tick jitter (tick start − scheduled start) p50 / p99;
- tick start → last setpoint of the tick handed to MAVSDK, p99;
- age of the position sample each tick used, p99 (target: one telemetry period + 5 ms);
- controller CPU (this process, MAVSDK's threads included) as a share of one core.

With ``--realtime-priority N`` every row is flown twice, as is and then with the control
loop SCHED_FIFO at N (``apf-mav fly --realtime-priority``; the mock stays as it is).

Targets: 50 vehicles at 50 Hz held (≥ 49 Hz sent each), jitter p99 ≤ 5 ms,
tick-to-sent p99 ≤ 5 ms, position age p99 ≤ 1/rate + 5 ms, on 2 cores.

    px4-sitl run 3 -- python benchmarks/bench_flight.py --px4

flies ``missions/formation_px4_sitl.yaml`` on the three real PX4 SITL instances the launcher
started, then the same mission on the mock (its default airframe, in another process), and
prints for each: setpoints per vehicle per second, tick jitter p50 / p99, position age p99,
and the time from take-off to arrival.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pymavlink import mavutil

from apf_mav.flight import Flight, FlightResult, check_realtime, fly
from apf_mav.mission import Mission
from sitl_mock.process import MockFleetProcess

SPACING = 3.0


def _tlog(path: Path) -> Iterator[Any]:
    """Every message of a .tlog, as pymavlink decodes it (``_timestamp`` in s)."""
    log = mavutil.mavlink_connection(str(path), dialect="common")
    try:
        while (msg := log.recv_match()) is not None:
            if msg.get_type() != "BAD_DATA":
                yield msg
    finally:
        log.close()


def formation(n: int, seconds: float, cruise: float = 3.0) -> dict[str, Any]:
    """A leader and n − 1 followers on a grid behind it, 3 m apart, homes below the starts."""
    cols = max(1, math.ceil(math.sqrt(n - 1)))
    vehicles: list[dict[str, Any]] = [
        {"id": "leader", "role": "leader", "start": [0.0, 0.0, 8.0], "home": [0.0, 0.0],
         "system_id": 1, "connection": "mock"}
    ]  # fmt: skip
    for k in range(n - 1):
        row, col = divmod(k, cols)
        off = [-SPACING * (row + 1), SPACING * (col - (cols - 1) / 2), 0.0]
        vehicles.append({
            "id": f"f{k + 1}", "role": "follower", "start": [off[0], off[1], 8.0],
            "home": [off[0], off[1]], "slot": {"offset": off}, "system_id": k + 2,
            "connection": "mock",
        })  # fmt: skip
    reach = seconds * cruise
    return {
        "version": 1, "name": f"bench{n}",
        "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0}, "ground": 0.0,
        "goal": [reach, 0.0, 8.0], "vehicles": vehicles,
        "flight": {"on_arrival": "hold", "on_abort": "hold", "arrival_hold_s": 0.5,
                   "cruise_speed": cruise,
                   "geofence": {"min": [-60, -60, 0], "max": [reach + 40, 60, 40]}},
    }  # fmt: skip


def run_one(
    n: int, rate: float, seconds: float, workdir: Path, realtime_priority: int | None = None
) -> dict[str, float]:
    path = workdir / f"bench{n}_{rate:g}.yaml"
    path.write_text(yaml.safe_dump(formation(n, seconds), sort_keys=False))
    mission = Mission.from_yaml(path)
    mock_log = workdir / f"mock{n}_{rate:g}.tlog"
    mock = MockFleetProcess.start(mission=path, fast=True, tlog=mock_log, timeout=60.0)
    window: dict[str, float] = {}
    mock_pid = mock.proc.pid

    def on_tick(flight: Flight) -> None:
        if "start" not in window:
            window["start"] = time.time()
            window["cpu0"] = time.process_time()
            window["wall0"] = time.monotonic()
            window["mock0"] = window["mock1"] = cpu_seconds(mock_pid)
        window["end"] = time.time()
        window["cpu1"] = time.process_time()
        window["wall1"] = time.monotonic()
        if flight.ticks % 25 == 0:  # /proc is read now and then: ~20 µs
            window["mock1"], window["mock_wall1"] = cpu_seconds(mock_pid), time.monotonic()

    try:
        result: FlightResult = asyncio.run(
            fly(mission, [mock.url(v.system_id) for v in mission.vehicles], rate_hz=rate,
                log_dir=workdir / "logs", on_tick=on_tick, connect_timeout=60.0,
                realtime_priority=realtime_priority)
        )  # fmt: skip
    finally:
        mock.stop()
    # the mock's side: setpoints received per vehicle, in the ticking window
    t0, t1 = window["start"], window["end"]
    received: Counter[int] = Counter()
    got_at: dict[int, list[float]] = {}
    for msg in _tlog(mock_log):
        t = round(msg._timestamp * 1e6) * 1e-6
        if t0 <= t <= t1 and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            received[msg.target_system] += 1
            got_at.setdefault(msg.target_system, []).append(t)
    # the controller's side: setpoints handed to MAVSDK, from the flight's own .tlog
    sent_at: dict[int, list[float]] = {}
    assert result.tlog is not None
    for msg in _tlog(result.tlog):
        t = round(msg._timestamp * 1e6) * 1e-6
        if t0 <= t <= t1 and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            sent_at.setdefault(msg.target_system, []).append(t)
    span = t1 - t0
    mock_cpu = (window["mock1"] - window["mock0"]) / (window.get("mock_wall1", 0) - window["wall0"])
    sent = result.setpoints / span  # per vehicle, per second
    got = np.array([received[v.system_id] for v in mission.vehicles]) / span
    cpu = (window["cpu1"] - window["cpu0"]) / (window["wall1"] - window["wall0"])
    return {
        "n": n,
        "rate": rate,
        "outcome_ok": float(result.outcome == "arrived"),
        "ticks": result.ticks,
        "span": span,
        "sent_min": float(sent.min()),
        "sent_mean": float(sent.mean()),
        "recv_mean": float(got.mean()),
        "resend_mean": float(np.maximum(got - sent, 0).mean()),
        "jitter_p50": float(np.percentile(result.tick_jitter, 50)) * 1e3,
        "jitter_p99": float(np.percentile(result.tick_jitter, 99)) * 1e3,
        "sent_p99": float(np.percentile(result.tick_to_sent, 99)) * 1e3,
        "age_p99": float(np.percentile(result.position_age, 99)) * 1e3,
        "cpu": cpu * 100,
        "mock_cpu": mock_cpu * 100,
        "gap_sent_p99": _gap_p99(sent_at) * 1e3,
        "gap_recv_p99": _gap_p99(got_at) * 1e3,
        "slowest_sent": min(len(v) for v in sent_at.values()) / span,
        # where the controller's time goes: ms per tick in each stage, and the telemetry
        # callbacks' share of a core over the flight
        **{f"ms {k}": v / max(result.ticks, 1) * 1e3 for k, v in result.stage_s.items()},
        "telemetry_share": result.telemetry_s / result.duration_s * 100,
    }


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (its threads included), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _gap_p99(times: dict[int, list[float]]) -> float:
    """p99 of the gaps between one vehicle's consecutive setpoints, all vehicles pooled."""
    gaps = [np.diff(np.asarray(t)) for t in times.values() if len(t) > 1]
    return float(np.percentile(np.concatenate(gaps), 99)) if gaps else math.nan


def breakdown(r: dict[str, float]) -> str:
    """The row's breakdown: ms per tick by stage, the telemetry callbacks' and the rest's
    share of a core (the rest: MAVSDK's own threads, the event loop, the watchdog)."""
    stages = {k[3:]: v for k, v in r.items() if k.startswith("ms ")}
    tick_share = sum(stages.values()) * r["rate"] / 10  # ms per tick × ticks/s → % of a core
    rest = r["cpu"] - tick_share - r["telemetry_share"]
    parts = " | ".join(f"{k} {v:.2f}" for k, v in stages.items())
    return (
        f"    ms/tick: {parts} (sum {sum(stages.values()):.2f}, {tick_share:.0f} % of a core)"
        f"\n    telemetry callbacks {r['telemetry_share']:.0f} % of a core | rest (MAVSDK's "
        f"threads, event loop, watchdog) {rest:.0f} %"
    )


def _event_time(result: FlightResult, prefix: str) -> float:
    """Seconds into the flight of its first event starting with ``prefix``."""
    for line in result.events:
        stamp, _, text = line.strip().partition(" s  ")
        if text.startswith(prefix):
            return float(stamp)
    raise SystemExit(f"no {prefix!r} event: {result.detail}")


def fly_mission(mission: Mission, urls: list[str]) -> dict[str, float]:
    """Fly ``mission`` on ``urls``; the loop's figures and the take-off → arrival time."""
    window: dict[str, float] = {}

    def on_tick(flight: Flight) -> None:
        window.setdefault("start", time.monotonic())
        window["end"] = time.monotonic()

    with tempfile.TemporaryDirectory(prefix="bench_flight_") as tmp:
        result = asyncio.run(
            fly(mission, urls, log_dir=Path(tmp), on_tick=on_tick, connect_timeout=60.0)
        )
    span = window["end"] - window["start"]
    return {
        "outcome_ok": float(result.outcome == "arrived"),
        "sent_mean": float((result.setpoints / span).mean()),
        "jitter_p50": float(np.percentile(result.tick_jitter, 50)) * 1e3,
        "jitter_p99": float(np.percentile(result.tick_jitter, 99)) * 1e3,
        "age_p99": float(np.percentile(result.position_age, 99)) * 1e3,
        "to_arrival": _event_time(result, "arrived") - _event_time(result, "armed"),
        "clearance": result.min_clearance,
        "separation": result.min_separation,
    }


def px4_versus_mock() -> int:
    """The SITL mission on real PX4 (the launcher's instances), then on the mock."""
    path = Path(__file__).resolve().parent.parent / "missions" / "formation_px4_sitl.yaml"
    mission = Mission.from_yaml(path)
    rows = {"PX4 v1.16 SITL": fly_mission(mission, [v.connection for v in mission.vehicles])}
    with MockFleetProcess.start(mission=path, timeout=60.0) as mock:
        rows["sitl_mock"] = fly_mission(mission, [mock.url(v.system_id) for v in mission.vehicles])
    for name, r in rows.items():
        print(
            f"{name:15s}: {'arrived' if r['outcome_ok'] else 'NOT ARRIVED'} | sent/vehicle "
            f"{r['sent_mean']:.1f}/s | jitter p50 {r['jitter_p50']:.2f} ms p99 "
            f"{r['jitter_p99']:.2f} ms | position age p99 {r['age_p99']:.1f} ms | take-off → "
            f"arrival {r['to_arrival']:.1f} s | clearance {r['clearance']:.2f} m, separation "
            f"{r['separation']:.2f} m",
            flush=True,
        )
    px4, mock_ = rows["PX4 v1.16 SITL"], rows["sitl_mock"]
    print(f"PX4 / mock: take-off → arrival {px4['to_arrival'] / mock_['to_arrival']:.2f}×")
    return 0 if all(r["outcome_ok"] for r in rows.values()) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="6,20,50")
    ap.add_argument("--rates", default="20,50")
    ap.add_argument("--seconds", type=float, default=15.0, help="mission length at cruise")
    ap.add_argument(
        "--px4", action="store_true", help="the SITL mission on real PX4, then on the mock"
    )
    ap.add_argument(
        "--realtime-priority", type=int, metavar="N",
        help="fly every row again with the control loop SCHED_FIFO at N",
    )  # fmt: skip
    a = ap.parse_args(argv)
    priorities: list[int | None] = [None]
    if a.realtime_priority is not None:
        check_realtime(a.realtime_priority)
        priorities.append(a.realtime_priority)
    if a.px4:
        return px4_versus_mock()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_flight_") as tmp:
        for n in (int(x) for x in a.sizes.split(",")):
            for rate, prio in ((float(x), p) for x in a.rates.split(",") for p in priorities):
                r = run_one(n, rate, a.seconds, Path(tmp), prio)
                rows.append(r)
                print(
                    f"{n:3d} vehicles {rate:4.0f} Hz"
                    f"{'' if prio is None else f' SCHED_FIFO {prio}'}: "
                    f"{'ok' if r['outcome_ok'] else 'NOT ARRIVED'}"
                    f" {r['ticks']:.0f} ticks over {r['span']:.1f} s | sent/vehicle "
                    f"{r['sent_mean']:.1f}/s (min {r['sent_min']:.1f}) | received "
                    f"{r['recv_mean']:.1f}/s of which MAVSDK re-sends {r['resend_mean']:.1f}/s"
                    f" | jitter p50 {r['jitter_p50']:.2f} ms p99 {r['jitter_p99']:.2f} ms | "
                    f"tick→sent p99 {r['sent_p99']:.2f} ms | position age p99 "
                    f"{r['age_p99']:.1f} ms (period {1000 / rate:.0f}) | CPU {r['cpu']:.0f} %"
                    f" (mock {r['mock_cpu']:.0f} %)\n    from the .tlogs: slowest vehicle "
                    f"{r['slowest_sent']:.1f} setpoints/s sent, gap between a vehicle's "
                    f"setpoints p99 {r['gap_sent_p99']:.1f} ms sent, {r['gap_recv_p99']:.1f} ms "
                    "received",
                    flush=True,
                )
                print(breakdown(r), flush=True)
    return 0 if all(r["outcome_ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
