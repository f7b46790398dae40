"""What the SITL suites share: the CLI flight as a subprocess, a watch on its .tlog, passive
observers of the autopilots' own streams, raw parameter access, the instances' pids.

Everything here talks to 127.0.0.1 only, inside the network namespace the launcher made.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from apf_mav.mission import Mission, Vehicle
from tests.flight.helpers import TlogFlight, read_flight
from tests.support.paths import ROOT
from tests.support.tlog import tlog_messages

#: MAV_MODE_FLAG_SAFETY_ARMED.
ARMED = 128
#: A vehicle touches down this close to its home (m, horizontally): the flight lands it
#: settled within LAND_TOLERANCE (0.25 m) of it, and between LAND and touchdown PX4 v1.16
#: SITL's reported position moves up to 1.38 m, in any direction and on all instances at
#: once (SIH's simulated GPS; 37 landings of thirteen SITL flights, their .tlogs); ArduCopter
#: SITL touched down within 0.06 m.
LANDED_WITHIN = 2.0
#: The controller's system id in the shipped missions.
CONTROLLER = 245
#: Flights are cut short this long into the mission phase (s).
CUT_AFTER_S = 1.0


def assert_landed_at_home(log: TlogFlight, vehicle: Vehicle) -> None:
    """From a flight's .tlog: ``vehicle`` touched down within :data:`LANDED_WITHIN` of its
    home, and its autopilot's last word is disarmed."""
    down = log.touchdown(vehicle.system_id)
    off = math.hypot(*(down[:2] - np.array(vehicle.home_xy)))
    assert off < LANDED_WITHIN, (vehicle.id, down)
    _, base_mode, _ = log.heartbeats[vehicle.system_id][-1]
    assert not base_mode & ARMED, f"{vehicle.id} still armed"


class CliFlight:
    """``python -m apf_mav fly MISSION`` as a subprocess, its log in ``logs``."""

    def __init__(self, mission: Path, logs: Path, *extra: str) -> None:
        self.logs = logs
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "apf_mav", "fly", str(mission), "--log", str(logs),
             "--no-live", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip
        self.out = ""
        self.err = ""

    def tlog(self) -> Path | None:
        found = sorted(self.logs.glob("*.tlog"))
        return found[-1] if found else None

    def events(self) -> list[str]:
        """The controller's STATUSTEXTs written so far (the .tlog is flushed every tick)."""
        path = self.tlog()
        if path is None:
            return []
        return [
            str(m.text)
            for _, m in tlog_messages(path)
            if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == CONTROLLER
        ]

    def wait_event(self, prefix: str, within: float) -> None:
        """Wait until the controller logged an event starting with ``prefix``."""
        end = time.monotonic() + within
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                self.finish(30)
                raise AssertionError(f"the flight ended before {prefix!r}: {self.err[-2000:]}")
            if any(e.startswith(prefix) for e in self.events()):
                return
            time.sleep(1.0)
        raise AssertionError(f"no event {prefix!r} within {within:g} s: {self.events()[-5:]}")

    def into_mission(self, after: float = CUT_AFTER_S) -> None:
        """Wait for the mission phase, then ``after`` s more: the formation is still well
        short of the first obstacle, so a flight cut short there lands in the open."""
        self.wait_event("mission", within=300)
        time.sleep(after)

    def cut_short(self, sig: signal.Signals) -> float:
        """:meth:`into_mission`, then send ``sig`` to the controller; returns when."""
        self.into_mission()
        return self.signal(sig)

    def signal(self, sig: signal.Signals) -> float:
        """Send ``sig``; returns when (monotonic s)."""
        self.proc.send_signal(sig)
        return time.monotonic()

    def finish(self, timeout: float) -> int:
        """Wait for the exit (kill it after ``timeout`` s); the exit code."""
        try:
            self.out, self.err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.out, self.err = self.proc.communicate()
            raise AssertionError(f"the flight did not end within {timeout:g} s") from None
        return self.proc.returncode


def assert_refused(
    flight: CliFlight, code: int, vehicle: str, autopilot: str, reason: str
) -> None:
    """A flight the autopilot refused: exit 1 and exactly one error line, naming
    ``vehicle`` and carrying the autopilot's own ``reason`` as "(``autopilot``: …)"."""
    assert code == 1, flight.out[-2000:]
    lines = [line for line in flight.err.splitlines() if line.strip()]
    assert len(lines) == 1, flight.err
    assert lines[0].startswith(f"error: vehicle {vehicle}: "), lines[0]
    assert f"({autopilot}: " in lines[0], lines[0]
    assert reason in lines[0], lines[0]


@dataclass
class Seen:
    """What an observer saw of one vehicle: (monotonic s, base_mode, custom_mode)."""

    heartbeats: list[tuple[float, int, int]] = field(default_factory=list)
    landed: list[tuple[float, int]] = field(default_factory=list)

    def armed(self) -> bool:
        return bool(self.heartbeats and self.heartbeats[-1][1] & ARMED)

    def first_mode_change_after(self, t0: float) -> float | None:
        """When the custom_mode first differed from the one in force at ``t0``."""
        before = [h for h in self.heartbeats if h[0] <= t0]
        if not before:
            return None
        mode = before[-1][2]
        for t, _, custom in self.heartbeats:
            if t > t0 and custom != mode:
                return t
        return None


class Observer:
    """A purely passive listener of the autopilots' own streams: it never sends a byte.

    PX4 SITL sends its GCS stream to UDP 14550 from boot; ArduPilot SITL streams heartbeats
    on its TCP ports (5763 + 10 i).
    """

    def __init__(self, urls: Sequence[str]) -> None:
        self.seen: dict[int, Seen] = {}
        self._stop = threading.Event()
        self._links = [mavutil.mavlink_connection(url, source_system=254) for url in urls]
        self._threads = [
            threading.Thread(target=self._run, args=(link,), daemon=True) for link in self._links
        ]
        for t in self._threads:
            t.start()

    def _run(self, link: Any) -> None:
        while not self._stop.is_set():
            msg = link.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            kind = msg.get_type()
            sid = msg.get_srcSystem()
            now = time.monotonic()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type not in (6, 18):
                self.seen.setdefault(sid, Seen()).heartbeats.append(
                    (now, int(msg.base_mode), int(msg.custom_mode))
                )
            elif kind == "EXTENDED_SYS_STATE":
                self.seen.setdefault(sid, Seen()).landed.append((now, int(msg.landed_state)))

    def wait(self, done: Callable[[], bool], within: float) -> bool:
        end = time.monotonic() + within
        while time.monotonic() < end:
            if done():
                return True
            time.sleep(0.2)
        return done()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        for link in self._links:
            link.close()


def set_param(
    url: str, system_id: int, name: str, value: float, *, px4_int: bool = False,
    source_system: int = CONTROLLER,
) -> None:  # fmt: skip
    """Set one parameter with pymavlink on ``url`` (when no one else holds the port) and
    wait for its echo: a REAL32, or with ``px4_int`` an INT32 as PX4 encodes it (bytewise
    in the float)."""
    link = mavutil.mavlink_connection(url, source_system=source_system, source_component=190)
    if px4_int:
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        kind = mavutil.mavlink.MAV_PARAM_TYPE_INT32
    else:
        wire, kind = float(value), mavutil.mavlink.MAV_PARAM_TYPE_REAL32
    try:
        if link.wait_heartbeat(timeout=20) is None:
            raise AssertionError(f"no heartbeat on {url}")
        for _ in range(10):
            link.mav.param_set_send(system_id, 1, name.encode(), wire, kind)
            msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name and msg.param_value == wire:
                return
        raise AssertionError(f"{name} = {value} not confirmed on {url}")
    finally:
        link.close()


#: SYS_STATUS sensor bits by name (MAV_SYS_STATUS_SENSOR_* less the prefix).
SENSOR_NAMES = {
    int(value): name.removeprefix("MAV_SYS_STATUS_").removeprefix("SENSOR_")
    for name, value in vars(mavutil.mavlink).items()
    if name.startswith("MAV_SYS_STATUS_") and isinstance(value, int) and value > 0
}


def unhealthy_sensors(present: int, enabled: int, health: int) -> list[str]:
    """The names of the sensors a SYS_STATUS reports present and enabled but not healthy."""
    bad = present & enabled & ~health
    return [SENSOR_NAMES.get(1 << b, f"bit {b}") for b in range(32) if bad >> b & 1]


def sick_instances(
    url: str, system_ids: Sequence[int], *, within: float, steady: float
) -> dict[int, list[str]]:
    """Listen to SYS_STATUS on ``url`` (no byte sent) until every one of ``system_ids`` has
    reported all its enabled sensors healthy for ``steady`` s, or ``within`` s have passed.
    Returns the instances that did not, each with the sensors it last reported unhealthy
    (nothing heard: "no SYS_STATUS"); empty when all are healthy."""
    link = mavutil.mavlink_connection(url, source_system=254)
    last: dict[int, list[str]] = {s: ["no SYS_STATUS"] for s in system_ids}
    healthy_since: dict[int, float] = {}

    def steady_now() -> list[int]:
        now = time.monotonic()
        return [s for s in system_ids if now - healthy_since.get(s, now) < steady]

    end = time.monotonic() + within
    try:
        while steady_now() and time.monotonic() < end:
            msg = link.recv_match(type="SYS_STATUS", blocking=True, timeout=0.5)
            if msg is None or msg.get_srcSystem() not in last:
                continue
            sid = msg.get_srcSystem()
            last[sid] = unhealthy_sensors(
                msg.onboard_control_sensors_present,
                msg.onboard_control_sensors_enabled,
                msg.onboard_control_sensors_health,
            )
            if last[sid]:
                healthy_since.pop(sid, None)
            else:
                healthy_since.setdefault(sid, time.monotonic())
    finally:
        link.close()
    return {s: last[s] or [f"healthy for less than {steady:g} s"] for s in steady_now()}


def restart_instances(launcher: Path, count: int) -> None:
    """Stop the launcher's instances and start ``count`` fresh ones, in this network
    namespace (the one ``launcher run`` made): what a user does with a sick simulator."""
    done = subprocess.run(
        [str(launcher), "start", str(count)], capture_output=True, text=True, timeout=120
    )
    if done.returncode != 0:
        raise AssertionError(f"{launcher} start {count} failed: {done.stderr[-2000:]}")


def pid_of(root: Path, pattern: str) -> int:
    """The pid in the launcher's ``run/<pattern>`` pid file."""
    return int((root / "run" / pattern).read_text().split()[0])


def resume(pid: int) -> None:
    """SIGCONT, if the process is still there."""
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGCONT)


#: Where the companions' peer buses listen in the onboard flights: BUS_PORT + k for the
#: mission's k-th vehicle (loopback, clear of the autopilots' 14540-14580, 18570+ and
#: ArduPilot's 5501-5783).
BUS_PORT = 14601


def fly_onboard(mission_path: Path, mission: Mission, logs: Path) -> None:
    """One ``apf-mav fly --vehicle`` process per vehicle, each with its own connection to
    its own autopilot only, the peers over loopback UDP. Every process exits 0; from each
    one's .tlog (its own autopilot's telemetry): the formation at the goal at the leader's
    arrival, each vehicle landed at its own home."""
    bus = {v.id: BUS_PORT + k for k, v in enumerate(mission.vehicles)}
    flights: dict[str, CliFlight] = {}
    for v in mission.vehicles:
        peers = [f"udpout://127.0.0.1:{bus[w.id]}" for w in mission.vehicles if w.id != v.id]
        folder = logs / v.id
        folder.mkdir()
        flights[v.id] = CliFlight(
            mission_path, folder, "--vehicle", v.id, "--bus", f"udpin://127.0.0.1:{bus[v.id]}",
            "--peers", *peers,
        )  # fmt: skip
    codes = {name: f.finish(timeout=450) for name, f in flights.items()}
    report = "\n".join(f"--- {n}\n{f.out[-2000:]}{f.err[-1000:]}" for n, f in flights.items())
    assert set(codes.values()) == {0}, report
    flown: dict[str, TlogFlight] = {}
    for v in mission.vehicles:
        tlog = flights[v.id].tlog()
        assert tlog is not None, v.id
        flown[v.id] = read_flight(tlog, mission)
    leader = mission.vehicles[mission.leader_index]
    t_arr = flown[leader.id].event_time("arrived")
    pos = np.array([flown[v.id].position_at(v.system_id, t_arr) for v in mission.vehicles])
    lead = pos[mission.leader_index]
    assert np.linalg.norm(lead - mission.goal_array) <= mission.flight.goal_tolerance
    for i, v in enumerate(mission.vehicles):
        if not v.is_leader:
            err = np.linalg.norm(pos[i] - (lead + mission.slot_offsets[i]))
            assert err <= mission.flight.slot_tolerance, (v.id, err)
        assert_landed_at_home(flown[v.id], v)
