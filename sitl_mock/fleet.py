"""N vehicles in one process, one thread, in real time.

A single ``selectors`` loop owns every socket: it wakes for incoming datagrams and for the
next tick (``physics_hz``, at least twice the fastest requested stream rate and a multiple
of it), steps every vehicle by the elapsed wall time, lets the referee look, and sends what
is due. No asyncio: the loop costs nothing while idle, and a test's event loop blocking for
a moment cannot stall the vehicles when the fleet runs in its own thread
(:mod:`sitl_mock.testing`).

Everything that touches vehicle state holds :attr:`Fleet.lock`, so other threads may query
and inject faults safely.
"""

from __future__ import annotations

import contextlib
import math
import selectors
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from sitl_mock.faults import VehicleFaults
from sitl_mock.framing import PacketRecorder
from sitl_mock.geo import EnuFrame
from sitl_mock.link import VehicleLink
from sitl_mock.mission import MockMission
from sitl_mock.referee import Contact, Referee
from sitl_mock.vehicle import Vehicle, VehicleConfig

__all__ = ["Fleet"]

#: Longest physics sub-step (s): keeps the first-order dynamics accurate when ticks are late
#: (Euler on the fastest airframe's 0.2 s time constant: dt/tau ≤ 0.2). A nominal 50 Hz tick
#: that arrives a little late stays one step.
MAX_SUBSTEP = 0.04
#: A tick later than this (s) is clipped: the simulation slips rather than jumps.
MAX_TICK_DT = 0.5
#: Fastest tick rate (Hz).
MAX_TICK_HZ = 200.0


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class Fleet:
    """The vehicles of ``mission`` on ports ``base_port + system_id - 1``.

    Parameters
    ----------
    mission : vehicles (system ids, homes) and obstacles, in the mission's ENU frame.
    base_port : the vehicle with system id s sends to ``127.0.0.1:base_port + s - 1``.
    config : one config for all vehicles, or one per system id.
    faults : fault knobs per system id (missing ids get none).
    tlog : path of a .tlog recording every packet sent and received, or None.
    log : where log lines go (default: stderr).
    """

    def __init__(
        self,
        mission: MockMission,
        base_port: int,
        *,
        config: VehicleConfig | Mapping[int, VehicleConfig] | None = None,
        faults: Mapping[int, VehicleFaults] | None = None,
        tlog: str | None = None,
        physics_hz: float = 50.0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        top = base_port + max(s.system_id for s in mission.vehicles) - 1
        if base_port < 1 or top > 65535:
            raise ValueError(f"base port {base_port} leaves no room for the system ids")
        self.mission = mission
        self.base_port = base_port
        self.physics_hz = physics_hz
        self.log = log or _stderr
        self.lock = threading.RLock()
        self.errors: list[str] = []
        self.ready = threading.Event()
        self._stop = False
        self._t0 = time.monotonic()
        self._tick_interval = 1.0 / physics_hz
        self._recorder = PacketRecorder(tlog) if tlog else None
        frame = EnuFrame(*mission.origin)
        self.vehicles: list[Vehicle] = []
        self.links: list[VehicleLink] = []
        self.faults: dict[int, VehicleFaults] = {}
        self.referee = Referee(mission.obstacles, mission.vehicle_radius)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        try:
            for spec in mission.vehicles:
                sid = spec.system_id
                cfg = config.get(sid) if isinstance(config, Mapping) else config
                home = frame.to_geodetic(*spec.home_enu)
                v = Vehicle(sid, home, spec.home_enu, cfg or VehicleConfig())
                f = (faults or {}).get(sid) or VehicleFaults(seed=sid)
                link = VehicleLink(
                    v,
                    ("127.0.0.1", base_port + sid - 1),
                    f,
                    self.time,
                    _wall_usec,
                    self._recorder,
                    on_error=self._error,
                )
                link.on_rates_changed = self._rates_changed
                self.vehicles.append(v)
                self.links.append(link)
                self.faults[sid] = f
        except BaseException:
            self.close()
            raise
        self._by_id = {link.vehicle.system_id: link for link in self.links}
        self._rates_changed()  # the flavours' default streams may want a faster tick

    # ------------------------------------------------------------------ access
    def time(self) -> float:
        """Seconds since the fleet was built."""
        return time.monotonic() - self._t0

    def link(self, system_id: int) -> VehicleLink:
        try:
            return self._by_id[system_id]
        except KeyError:
            raise KeyError(f"no vehicle with system id {system_id}") from None

    @property
    def contacts(self) -> list[Contact]:
        return list(self.referee.contacts)

    # ------------------------------------------------------------------ loop
    def _rates_changed(self) -> None:
        """Tick at ``physics_hz``, at least twice the fastest stream, and a whole multiple of
        it, so that the fastest streams go out exactly on their interval (see
        :attr:`~sitl_mock.telemetry.Telemetry.slack`)."""
        top = max((link.telemetry.max_rate() for link in self.links), default=0.0)
        hz = max(self.physics_hz, 2.0 * top)
        if top > 0:
            hz = top * math.ceil(hz / top - 1e-9)
        self._tick_interval = 1.0 / min(hz, MAX_TICK_HZ)
        for link in self.links:
            link.telemetry.slack = 0.5 * self._tick_interval

    def request_stop(self) -> None:
        """Ask the loop to return (safe from signal handlers and other threads)."""
        self._stop = True
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def run(self, on_ready: Callable[[Fleet], None] | None = None) -> None:
        """Run until :meth:`request_stop`. ``on_ready`` is called once every vehicle is ready."""
        sel = selectors.DefaultSelector()
        try:
            for link in self.links:
                sel.register(link.sock, selectors.EVENT_READ, link)
            sel.register(self._wake_r, selectors.EVENT_READ, None)
            last = self.time()
            next_tick = last
            while not self._stop:
                timeout = next_tick - self.time()
                events = sel.select(timeout if timeout > 0 else 0)
                with self.lock:
                    for key, _ in events:
                        if key.data is None:
                            self._drain_wake()
                            continue
                        try:
                            key.data.on_readable()
                        except Exception as e:  # never fatal; kept for the tests to see
                            self._error(f"vehicle {key.data.vehicle.system_id} rx: {e!r}")
                    now = self.time()
                    if now >= next_tick:
                        self._tick(now - last, now)
                        last = now
                        next_tick += self._tick_interval
                        if next_tick <= now:
                            next_tick = now + self._tick_interval
                        if on_ready is not None and self.ready.is_set():
                            cb, on_ready = on_ready, None
                            cb(self)
        finally:
            sel.close()

    def _drain_wake(self) -> None:
        try:
            while self._wake_r.recv(64):
                pass
        except OSError:
            pass

    def _error(self, text: str) -> None:
        self.errors.append(text)
        self.log(f"sitl_mock: error: {text}")

    def _tick(self, dt: float, now: float) -> None:
        dt = min(dt, MAX_TICK_DT)
        n = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
        h = dt / n
        for link in self.links:
            v = link.vehicle
            link.faults.apply(v, now)
            try:
                for _ in range(n):
                    v.step(h)
            except Exception as e:
                self._error(f"vehicle {v.system_id} step: {e!r}")
        if len(self.vehicles) > 1 or self.referee.obstacles:
            self._referee(now)
        if not self.ready.is_set() and all(v.healthy or v.never_healthy for v in self.vehicles):
            self.ready.set()
        for link in self.links:
            try:
                link.tick(now)
            except Exception as e:
                self._error(f"vehicle {link.vehicle.system_id} tx: {e!r}")
        if self._recorder is not None:
            self._recorder.flush()

    def _referee(self, now: float) -> None:
        pos = np.array([v.world_enu() for v in self.vehicles])
        ids = [v.system_id for v in self.vehicles]
        for c in self.referee.check(now, ids, pos):
            text = f"REFEREE: contact with {c.other}, {c.distance:.2f} m"
            self.link(c.system_id).vehicle.say(2, text)
            x, y, z = c.position
            self.log(
                f"sitl_mock: t={c.time:.2f} vehicle {c.system_id}: contact with {c.other} "
                f"(distance {c.distance:.3f} m) at ENU ({x:.2f}, {y:.2f}, {z:.2f})"
            )

    # ------------------------------------------------------------------ results
    def summary(self) -> dict[str, Any]:
        """Per vehicle: its autopilot and final mode (firmware-neutral ``final_mode``, the
        firmware's own ``autopilot_mode``), armed and landed state, flight time, distance,
        battery, referee contacts and packet counts; the run's duration and errors."""
        with self.lock:
            out: list[dict[str, Any]] = []
            for link in self.links:
                v = link.vehicle
                mine = [c for c in self.referee.contacts if c.system_id == v.system_id]
                out.append(
                    {
                        "system_id": v.system_id,
                        "autopilot": v.autopilot.name,
                        "flight_time_s": round(v.flight_time, 3),
                        "distance_m": round(v.distance, 3),
                        "collisions": len(mine),
                        "contacts": [c.as_dict() for c in mine],
                        "dropped_packets": link.stats.dropped,
                        "link": link.stats.as_dict(),
                        "final_mode": v.mode.name,
                        "autopilot_mode": v.autopilot.mode_name(),
                        "armed": v.armed,
                        "landed_state": v.landed_state.name,
                        "position_enu": [round(c, 3) for c in v.world_enu()],
                        "battery": round(v.battery, 3),
                    }
                )
            return {
                "duration_s": round(self.time(), 3),
                "base_port": self.base_port,
                "vehicle_count": len(out),
                "collisions": len(self.referee.contacts),
                "errors": list(self.errors),
                "vehicles": out,
            }

    def close(self) -> None:
        """Close every socket and the tlog (idempotent)."""
        for link in self.links:
            link.close()
        for s in (self._wake_r, self._wake_w):
            s.close()
        if self._recorder is not None:
            self._recorder.close()


def _wall_usec() -> int:
    return time.time_ns() // 1000
