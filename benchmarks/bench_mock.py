"""CPU cost of the mock fleet per vehicle at default stream rates (target ≤ 0.5 % of a core).

Each fleet runs as ``python -m sitl_mock`` in its own process, as ``apf-mav fly --mock`` runs
it; its CPU is read from /proc over a steady-state window after a warm-up, so interpreter
start-up and imports do not count. The benchmark binds the client ports (so packets land in a
socket, as with MAVSDK listening) and, in the "offboard" rows, streams a 20 Hz velocity setpoint
to every vehicle, which is what MAVSDK does in offboard. Ratios are against the target and
against the 1-vehicle fleet measured in the same run (the per-vehicle baseline).

    python benchmarks/bench_mock.py [--seconds 5] [--counts 6 20 100]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sitl_mock.testing import free_base_port

TARGET_PER_VEHICLE = 0.005  # of one core
CLK_TCK = os.sysconf("SC_CLK_TCK")
SETPOINT_HZ = 20.0


def proc_cpu_seconds(pid: int) -> float:
    """CPU time of ``pid``'s main thread (the fleet loop): /proc schedstat, in ns, else the
    10 ms-granular utime + stime of /proc stat."""
    try:
        return int(Path(f"/proc/{pid}/schedstat").read_text().split()[0]) * 1e-9
    except (OSError, ValueError, IndexError):
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK


def measure(count: int, seconds: float, setpoints: bool, warmup: float = 1.5) -> float:
    """Fraction of one core the fleet process uses, steady state."""
    base = free_base_port(count)
    sinks: list[socket.socket] = []
    for i in range(count):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", base + i))
        s.setblocking(False)
        sinks.append(s)
    cmd = [sys.executable, "-m", "sitl_mock", "--count", str(count), "--base-port", str(base)]
    cmd += ["--ready-delay", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    peers: list[tuple[str, int] | None] = [None] * count
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line.startswith("sitl_mock ready"):
            raise RuntimeError(f"fleet did not start: {line!r}")

        def pump(until: float) -> None:
            period = 1.0 / SETPOINT_HZ
            nxt = time.monotonic()
            while time.monotonic() < until:
                for i, s in enumerate(sinks):
                    try:
                        while True:
                            _, addr = s.recvfrom(4096)
                            peers[i] = addr
                    except BlockingIOError:
                        pass
                    peer = peers[i]
                    if setpoints and peer is not None:
                        msg = mav.set_position_target_local_ned_encode(
                            0, i + 1, 1, 1, 0x9C7, 0, 0, 0, 0.0, 0.0, 0.0, 0, 0, 0, 0.0, 0
                        )
                        s.sendto(msg.pack(mav), peer)
                nxt += period
                time.sleep(max(0.0, nxt - time.monotonic()))

        pump(time.monotonic() + warmup)
        c0, t0 = proc_cpu_seconds(proc.pid), time.monotonic()
        pump(t0 + seconds)
        c1, t1 = proc_cpu_seconds(proc.pid), time.monotonic()
        return (c1 - c0) / (t1 - t0)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
        for s in sinks:
            s.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--counts", type=int, nargs="+", default=[6, 20, 100])
    a = ap.parse_args()
    cores = os.cpu_count()
    print(f"sitl_mock CPU per vehicle, default rates, {a.seconds:.0f} s windows, {cores} cores")
    print(f"target: {TARGET_PER_VEHICLE:.2%} of one core per vehicle")
    header = (
        f"{'vehicles':>8} {'load':>9} {'fleet CPU':>10} {'per vehicle':>12} "
        f"{'vs target':>10} {'vs 1-veh':>9}"
    )
    for setpoints in (False, True):
        load = "offboard" if setpoints else "idle"
        print()
        print(header)
        one = measure(1, a.seconds, setpoints)
        ratio = one / TARGET_PER_VEHICLE
        print(f"{1:>8} {load:>9} {one:>10.2%} {one:>12.3%} {ratio:>9.2f}x {1.0:>8.2f}x")
        for n in a.counts:
            cpu = measure(n, a.seconds, setpoints)
            per = cpu / n
            print(
                f"{n:>8} {load:>9} {cpu:>10.2%} {per:>12.3%} "
                f"{per / TARGET_PER_VEHICLE:>9.2f}x {per / one:>8.2f}x"
            )


if __name__ == "__main__":
    main()
