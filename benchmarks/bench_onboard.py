"""One planner per companion computer over a poor radio, beside the centralised flight.

    python benchmarks/bench_onboard.py [--mission missions/formation.yaml]
        [--loss 0,10,20,40] [--latency 0,100,300] [--grid] [--seed 1] [--timeout 600]
        [--keep DIR]

First the mission is flown centralised (one ``apf-mav fly`` process commanding every
vehicle), then once per cell with one ``apf-mav fly --vehicle ID`` process
per vehicle, each connected to its own mock autopilot only and hearing the others through
the mock radio (``python -m sitl_mock.radio``: every copy of a peer message lost with the
cell's probability, delivered the cell's latency late). The cells are each loss at no
latency, then each latency at no loss; ``--grid``: every (loss, latency) pair. A flight
takes about 2.5 minutes. The vehicles are ``python -m
sitl_mock --fast`` in another process (the shipped formation: six). Every process of the
fleet runs under ``nice -n 19`` so that the mock, standing in for six autopilots on their own
hardware, is not starved on a 2-core machine.

Read back from the flights' own logs with ``apf-mav replay``'s summary (the companions'
.tlogs merged), the same way for both architectures:

- the outcome (reached, aborted, ...), the least separation between two vehicles while
  either is airborne (take-off to landing), and the mock referee's count of contacts;
- formation error (followers' distance to their slots, leader + offset), mean / p95 / max,
  pooled over the followers' samples in the mission window (mission start to arrival);
- time to arrival: mission start to the first arrival event;
- CPU per companion process: user + system seconds over its whole life (connect, preflight,
  take-off, mission, landing) and that as a share of one core, mean and max over the fleet;
  for the centralised row, the one controller process's;
- the radio's delivered share of the peer messages (it counts its own losses).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from bench_flight import cpu_seconds

from apf_mav.logs.reader import read_logs
from apf_mav.logs.replay import ReplaySummary, summarise
from apf_mav.mission import Mission
from sitl_mock.ports import free_base_port
from sitl_mock.process import MockFleetProcess
from sitl_mock.radio import RadioProcess

ROOT = Path(__file__).resolve().parent.parent
FLY = [sys.executable, "-m", "apf_mav.cli", "fly"]
NICE = ["nice", "-n", "19"]


@dataclass
class Watched:
    """A process of the flight and its CPU time, read from /proc while it runs."""

    name: str
    proc: subprocess.Popen[bytes]
    started: float = field(default_factory=time.monotonic)
    cpu: float = 0.0
    ended: float = math.nan

    def sample(self) -> None:
        if self.proc.poll() is None:
            # it may end between the poll and the read: then the last sample stands
            with contextlib.suppress(FileNotFoundError, ProcessLookupError, IndexError):
                self.cpu = cpu_seconds(self.proc.pid)
        elif math.isnan(self.ended):
            self.ended = time.monotonic()

    @property
    def share(self) -> float:
        """CPU seconds per second of its life (the last sample's)."""
        end = self.ended if math.isfinite(self.ended) else time.monotonic()
        return self.cpu / max(end - self.started, 1e-9)


def _watch(procs: list[Watched], timeout: float) -> None:
    """Sample every process's CPU time every 0.2 s until all have ended; at the timeout the
    stragglers get SIGINT (they hold, then on_abort), then SIGKILL."""
    end = time.monotonic() + timeout
    while any(p.proc.poll() is None for p in procs):
        for p in procs:
            p.sample()
        if time.monotonic() > end:
            for p in procs:
                if p.proc.poll() is None:
                    p.proc.send_signal(2)
            try:
                for p in procs:
                    p.proc.wait(30)
            except subprocess.TimeoutExpired:
                for p in procs:
                    p.proc.kill()
            break
        time.sleep(0.2)
    for p in procs:
        p.proc.wait()
        p.sample()


def _launch(name: str, cmd: list[str], out: Path) -> Watched:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with out.open("wb") as f:
        proc = subprocess.Popen(
            [*NICE, *cmd], stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env,
            start_new_session=True,
        )  # fmt: skip
    return Watched(name, proc)


@dataclass
class Row:
    label: str
    outcome: str
    arrival_s: float
    err: tuple[float, float, float]  # mean, p95, max (m)
    min_sep: float
    closest: str  # who came closest to whom, and when
    cpu_s: tuple[float, float]  # mean, max CPU seconds per process
    share: tuple[float, float]  # mean, max share of one core per process
    delivered: float  # the radio's delivered share (1 for the centralised flight)
    codes: list[int]
    contacts: int  # the mock's referee: vehicle-vehicle and vehicle-obstacle contacts


def _measure(
    label: str, logs: list[Path], mission: Mission, procs: list[Watched], delivered: float,
    referee: dict[str, Any] | None,
) -> Row:  # fmt: skip
    summary: ReplaySummary = summarise(read_logs(logs), mission)
    followers = [v.id for v in mission.vehicles if not v.is_leader]
    errs = np.concatenate([summary.formation_t.get(f, np.array([])) for f in followers])
    errs = errs[np.isfinite(errs)]
    err = (
        (float(errs.mean()), float(np.percentile(errs, 95)), float(errs.max()))
        if len(errs)
        else (math.nan,) * 3
    )
    window = summary.window
    arrival = window[1] - window[0] if window and summary.outcome == "reached" else math.nan
    seps = [min(v.separation.values(), default=math.inf) for v in summary.vehicles]
    closest = _closest(summary)
    cpu = np.array([p.cpu for p in procs])
    share = np.array([p.share for p in procs])
    return Row(
        label=label,
        outcome=str(summary.outcome),
        arrival_s=arrival,
        err=err,
        min_sep=min(seps, default=math.inf),
        closest=closest,
        cpu_s=(float(cpu.mean()), float(cpu.max())),
        share=(float(share.mean()), float(share.max())),
        delivered=delivered,
        codes=[int(p.proc.returncode) for p in procs],
        contacts=-1 if referee is None else int(referee["collisions"]),
    )


def _closest(summary: ReplaySummary) -> str:
    """Where the least separation happened: the two vehicles and the moment, against the
    mission window (the separation is measured from take-off to landing)."""
    t = summary.track.t
    best, who, at = math.inf, "", math.nan
    for vid, series in summary.separation_t.items():
        if np.isfinite(series).any():
            k = int(np.nanargmin(series))
            if series[k] < best:
                best, who, at = float(series[k]), vid, float(t[k])
    if not who:
        return ""
    others = {v.id: v for v in summary.vehicles}[who].separation
    other = min(others, key=lambda o: others[o])
    w = summary.window
    if w is None:
        when = f"at {at:.0f} s"
    elif at < w[0]:
        when = f"{w[0] - at:.0f} s before the mission"
    elif at <= w[1]:
        when = f"{at - w[0]:.0f} s into the mission"
    else:
        when = f"{at - w[1]:.0f} s after arrival"
    return f"{who}–{other}, {when}"


def centralised(path: Path, mission: Mission, work: Path, timeout: float) -> Row:
    work.mkdir()
    mock = MockFleetProcess.start(mission=path, fast=True, new_session=True)
    try:
        cmd = [*FLY, str(path), "--no-live", "--log", str(work / "logs")]
        for v in mission.vehicles:
            cmd += ["--connect", f"{v.id}={mock.url(v.system_id)}"]
        p = _launch("controller", cmd, work / "controller.out")
        _watch([p], timeout)
    finally:
        referee = mock.stop(missing_ok=True)
    _check_exit([p], work)
    logs = sorted((work / "logs").glob("*.tlog"))
    return _measure("centralised", logs, mission, [p], 1.0, referee)


def onboard(
    path: Path, mission: Mission, work: Path, loss: float, latency: float, seed: int,
    timeout: float,
) -> Row:  # fmt: skip
    work.mkdir()
    n = len(mission.vehicles)
    mock = MockFleetProcess.start(mission=path, fast=True, new_session=True)
    base = free_base_port(2 * n)
    nodes = [(base + k, base + n + k) for k in range(n)]
    radio = RadioProcess.start(nodes, latency=latency, loss=loss, seed=seed)
    procs: list[Watched] = []
    try:
        for k, v in enumerate(mission.vehicles):
            cmd = [
                *FLY, str(path), "--vehicle", v.id,
                "--connect", f"{v.id}={mock.url(v.system_id)}",
                "--bus", f"udpin://127.0.0.1:{nodes[k][1]}",
                "--peers", f"udpout://127.0.0.1:{nodes[k][0]}",
                "--no-live", "--log", str(work / v.id),
            ]  # fmt: skip
            procs.append(_launch(v.id, cmd, work / f"{v.id}.out"))
        _watch(procs, timeout)
    finally:
        for p in procs:
            if p.proc.poll() is None:
                p.proc.kill()
                p.proc.wait()
        stats = radio.stop()
        referee = mock.stop(missing_ok=True)
    _check_exit(procs, work)
    delivered = math.nan
    if stats is not None:
        lost, got = sum(stats["lost"]), sum(stats["delivered"])
        delivered = got / max(lost + got, 1)
    logs = [log for v in mission.vehicles for log in sorted((work / v.id).glob("*.tlog"))]
    label = f"onboard, loss {loss * 100:.0f} %, latency {latency * 1e3:.0f} ms"
    return _measure(label, logs, mission, procs, delivered, referee)


def _check_exit(procs: list[Watched], work: Path) -> None:
    """A process that crashed (not a flight that aborted: that is a result) ends the run."""
    for p in procs:
        if p.proc.returncode not in (0, 1):
            tail = (work / f"{p.name}.out").read_text(errors="replace")[-1500:]
            raise SystemExit(f"{p.name} exited {p.proc.returncode}:\n{tail}")


def _fmt(r: Row, base: Row) -> str:
    ratio = r.arrival_s / base.arrival_s if math.isfinite(r.arrival_s) else math.nan
    mean, p95, mx = r.err
    arrival = f"{r.arrival_s:.1f} s ({ratio:.2f}×)" if math.isfinite(ratio) else "—"
    return (
        f"| {r.label} | {r.outcome} | {r.contacts} | {arrival} | "
        f"{mean:.2f} / {p95:.2f} / {mx:.2f} m | {r.min_sep:.2f} m ({r.closest}) | "
        f"{r.cpu_s[0]:.1f} / {r.cpu_s[1]:.1f} s "
        f"({r.share[0] * 100:.0f} / {r.share[1] * 100:.0f} %) | {r.delivered * 100:.0f} % |"
    )


def cells(losses: list[float], latencies: list[float], *, grid: bool) -> list[tuple[float, float]]:
    """(loss, latency) of each onboard flight: every pair with ``grid``; otherwise each loss
    at the least latency, then each other latency at the least loss."""
    if grid:
        return [(loss, lat) for lat in latencies for loss in losses]
    out = [(loss, min(latencies)) for loss in losses]
    return out + [(min(losses), lat) for lat in latencies if (min(losses), lat) not in out]


def _floats(text: str, scale: float) -> list[float]:
    return [float(x) * scale for x in text.split(",") if x.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "formation.yaml")
    ap.add_argument("--loss", default="0,10,20,40", help="percent, comma-separated")
    ap.add_argument("--latency", default="0,100,300", help="ms, comma-separated")
    ap.add_argument("--grid", action="store_true", help="every (loss, latency) pair")
    ap.add_argument("--seed", type=int, default=1, help="the radio's RNG seed")
    ap.add_argument("--timeout", type=float, default=600.0, help="per flight (s)")
    ap.add_argument("--keep", type=Path, help="keep every flight's logs and output here")
    args = ap.parse_args()
    path = args.mission.resolve()
    mission = Mission.from_yaml(path)
    losses, latencies = _floats(args.loss, 0.01), _floats(args.latency, 1e-3)
    if not losses or not latencies:
        ap.error("--loss and --latency need at least one value each")
    print(
        f"{mission.name}: {len(mission.vehicles)} vehicles, {len(mission.obstacles)} obstacles; "
        f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores",
        flush=True,
    )
    print(
        "| flight | outcome | contacts | mission start → arrival (× centralised) | formation error "
        "mean / p95 / max | least separation | CPU per process mean / max (share of a "
        "core) | peer messages delivered |"
    )
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench_onboard_") as tmp:
        work = Path(tmp) if args.keep is None else args.keep
        work.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        base = centralised(path, mission, work / "central", args.timeout)
        print(_fmt(base, base), flush=True)
        for loss, latency in cells(losses, latencies, grid=args.grid):
            name = f"loss{loss * 100:.0f}_lat{latency * 1e3:.0f}"
            row = onboard(path, mission, work / name, loss, latency, args.seed, args.timeout)
            print(_fmt(row, base), flush=True)
        print(f"({time.monotonic() - t0:.0f} s in all)")


if __name__ == "__main__":
    main()
