"""Start a mock fleet from tests: in-process (:class:`MockFleet`) or as a subprocess
(:class:`MockFleetProcess`), on free ports, and the :func:`mock_fleet` pytest fixture.

In-process::

    with MockFleet.start(count=6, config=VehicleConfig.fast()) as fleet:   # or: async with
        urls = fleet.urls                      # ["udpin://127.0.0.1:P", ...] for MAVSDK
        fleet.state(1).mode                    # a VehicleSnapshot
        fleet.inject(2, link_loss=(fleet.time, fleet.time + 3.0))
    fleet.summary                              # the exit summary (dict), after the block

The fleet runs its own thread, so it keeps flying while the test's event loop waits on MAVSDK.
Use the fixture from another test package with ``from sitl_mock.testing import mock_fleet``
in its ``conftest.py``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from importlib.util import find_spec
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from sitl_mock.faults import VehicleFaults
from sitl_mock.fleet import Fleet
from sitl_mock.link import LinkStats
from sitl_mock.mission import MockMission, default_layout, load_mission
from sitl_mock.ports import MockFleetError, free_base_port
from sitl_mock.referee import Contact
from sitl_mock.vehicle import VehicleConfig, VehicleSnapshot

__all__ = [
    "MockFleet",
    "MockFleetError",
    "MockFleetProcess",
    "free_base_port",
    "mock_fleet",
]

def _mission(count: int | None, mission: str | Path | MockMission | None) -> MockMission:
    if mission is None:
        return default_layout(count or 1)
    m = mission if isinstance(mission, MockMission) else load_mission(mission)
    if count is not None and count != len(m.vehicles):
        raise MockFleetError(f"count={count} but the mission has {len(m.vehicles)} vehicles")
    return m


class VehicleHandle:
    """One vehicle of a running :class:`MockFleet`."""

    def __init__(self, fleet: MockFleet, system_id: int) -> None:
        self._fleet = fleet
        self.system_id = system_id

    @property
    def state(self) -> VehicleSnapshot:
        return self._fleet.state(self.system_id)

    @property
    def stats(self) -> LinkStats:
        return self._fleet.stats(self.system_id)

    @property
    def address(self) -> tuple[str, int]:
        """The vehicle's own UDP address (where it receives)."""
        return self._fleet.fleet.link(self.system_id).address

    @property
    def url(self) -> str:
        return self._fleet.url(self.system_id)

    def inject(self, **knobs: Any) -> None:
        self._fleet.inject(self.system_id, **knobs)

    def set_param(self, name: str, value: float) -> None:
        self._fleet.set_param(self.system_id, name, value)


class MockFleet:
    """A :class:`~sitl_mock.fleet.Fleet` running in a background thread of this process."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.summary: dict[str, Any] | None = None
        self._thread = threading.Thread(target=fleet.run, name="sitl_mock", daemon=True)
        self._thread.start()

    @classmethod
    def start(
        cls,
        count: int | None = None,
        *,
        mission: str | Path | MockMission | None = None,
        base_port: int | None = None,
        config: VehicleConfig | Mapping[int, VehicleConfig] | None = None,
        faults: Mapping[int, VehicleFaults] | None = None,
        tlog: str | Path | None = None,
        physics_hz: float = 50.0,
        log: Callable[[str], None] | None = None,
    ) -> MockFleet:
        """Start ``count`` vehicles (or the mission's) on free ports unless ``base_port``."""
        m = _mission(count, mission)
        base = (
            base_port
            if base_port is not None
            else free_base_port(max(v.system_id for v in m.vehicles))
        )
        fleet = Fleet(
            m,
            base,
            config=config,
            faults=faults,
            tlog=str(tlog) if tlog is not None else None,
            physics_hz=physics_hz,
            log=log,
        )
        return cls(fleet)

    # ------------------------------------------------------------------ addresses
    @property
    def base_port(self) -> int:
        return self.fleet.base_port

    @property
    def system_ids(self) -> list[int]:
        return [v.system_id for v in self.fleet.vehicles]

    def url(self, system_id: int) -> str:
        """The MAVSDK URL on which vehicle ``system_id`` is heard."""
        self.fleet.link(system_id)
        return f"udpin://127.0.0.1:{self.base_port + system_id - 1}"

    @property
    def urls(self) -> list[str]:
        return [self.url(s) for s in self.system_ids]

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Fleet time (s): the clock of the fault windows."""
        return self.fleet.time()

    def vehicle(self, system_id: int) -> VehicleHandle:
        self.fleet.link(system_id)
        return VehicleHandle(self, system_id)

    def state(self, system_id: int) -> VehicleSnapshot:
        with self.fleet.lock:
            return self.fleet.link(system_id).vehicle.snapshot()

    def stats(self, system_id: int) -> LinkStats:
        with self.fleet.lock:
            s = self.fleet.link(system_id).stats
            return LinkStats(**{k: getattr(s, k) for k in s.__dataclass_fields__})

    @property
    def contacts(self) -> list[Contact]:
        with self.fleet.lock:
            return self.fleet.contacts

    def wait_ready(self, timeout: float = 10.0) -> None:
        if not self.fleet.ready.wait(timeout):
            raise MockFleetError(f"fleet not ready within {timeout} s")

    def wait_for(
        self, predicate: Callable[[MockFleet], bool], timeout: float, what: str = "condition"
    ) -> None:
        """Poll ``predicate(self)`` every 20 ms (blocking) until true or ``timeout`` s."""
        end = time.monotonic() + timeout
        while not predicate(self):
            if time.monotonic() > end:
                raise MockFleetError(f"timed out after {timeout} s waiting for {what}")
            time.sleep(0.02)

    # ------------------------------------------------------------------ control
    def inject(
        self,
        system_id: int,
        *,
        link_loss: tuple[float, float] | None = None,
        drop_probability: float | None = None,
        deny_arming: bool | None = None,
        reject_offboard: bool | None = None,
        gps_loss: tuple[float, float] | None = None,
        battery: str | None = None,
        never_healthy: bool | None = None,
        seed: int | None = None,
    ) -> None:
        """Change a vehicle's fault knobs; windows are in fleet time (:attr:`time`).

        ``battery`` is "ok", "low" or "critical" (from now on).
        """
        with self.fleet.lock:
            f = self.fleet.faults[self.fleet.link(system_id).vehicle.system_id]
            if link_loss is not None:
                f.link_loss.append((float(link_loss[0]), float(link_loss[1])))
            if drop_probability is not None:
                if not 0.0 <= drop_probability <= 1.0:
                    raise ValueError(f"drop_probability must be in [0, 1], got {drop_probability}")
                f.drop_probability = drop_probability
            if seed is not None:
                f.rng.seed(seed)
            if deny_arming is not None:
                f.deny_arming = deny_arming
            if reject_offboard is not None:
                f.reject_offboard = reject_offboard
            if gps_loss is not None:
                f.gps_loss.append((float(gps_loss[0]), float(gps_loss[1])))
            if never_healthy is not None:
                f.never_healthy = never_healthy
            if battery is not None:
                now = self.fleet.time()
                if battery == "ok":
                    f.battery_low_at = f.battery_critical_at = None
                elif battery == "low":
                    f.battery_low_at, f.battery_critical_at = now, None
                elif battery == "critical":
                    f.battery_critical_at = now
                else:
                    raise ValueError(f"battery must be ok, low or critical, got {battery!r}")

    def set_param(self, system_id: int, name: str, value: float) -> None:
        """Set a PX4 parameter directly (as if loaded from the airframe file)."""
        with self.fleet.lock:
            if not self.fleet.link(system_id).vehicle.set_param(name, value):
                raise KeyError(f"unknown parameter {name!r}")

    def stop(self, timeout: float = 5.0) -> dict[str, Any]:
        """Stop the loop, close every socket; returns the exit summary (idempotent)."""
        if self.summary is not None:
            return self.summary
        self.fleet.request_stop()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise MockFleetError(f"fleet thread did not stop within {timeout} s")
        self.summary = self.fleet.summary()
        self.fleet.close()
        return self.summary

    def __enter__(self) -> MockFleet:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    async def __aenter__(self) -> MockFleet:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


class MockFleetProcess:
    """``python -m sitl_mock`` as a subprocess: its CPU never disturbs the caller's loop.

    Control is by command-line flags (faults included) and signals; :meth:`stop` sends
    SIGINT and returns the exit summary the process wrote.
    """

    def __init__(
        self,
        proc: subprocess.Popen[str],
        base_port: int,
        count: int,
        summary: Path,
        tmp: tempfile.TemporaryDirectory[str],
        system_ids: Sequence[int] | None = None,
    ) -> None:
        self.proc = proc
        self.base_port = base_port
        self.count = count
        self._ids = list(system_ids) if system_ids is not None else list(range(1, count + 1))
        self.summary_path = summary
        self.summary: dict[str, Any] | None = None
        self.ready_line = ""
        self.stdout_lines: list[str] = []
        """Everything the fleet printed on stdout (the ready line, the summary)."""
        self.stderr_lines: list[str] = []
        """Its log: referee contacts, errors."""
        self._ready = threading.Event()
        self._tmp = tmp
        # Drain both pipes all along: a fleet blocked on a full pipe would stop flying.
        self._readers = [
            threading.Thread(target=self._drain, args=(proc.stdout, self.stdout_lines, True)),
            threading.Thread(target=self._drain, args=(proc.stderr, self.stderr_lines, False)),
        ]
        for t in self._readers:
            t.daemon = True
            t.start()

    def _drain(self, pipe: Any, lines: list[str], watch_ready: bool) -> None:
        for line in pipe:
            lines.append(line.rstrip("\n"))
            if watch_ready and not self._ready.is_set() and line.startswith("sitl_mock ready"):
                self.ready_line = line.strip()
                self._ready.set()

    @classmethod
    def start(
        cls,
        count: int | None = None,
        *,
        mission: str | Path | None = None,
        base_port: int | None = None,
        args: Sequence[str] = (),
        tlog: str | Path | None = None,
        fast: bool = False,
        timeout: float = 20.0,
    ) -> MockFleetProcess:
        """Launch the fleet and wait for its ready line."""
        m = _mission(count, mission)
        n = max(v.system_id for v in m.vehicles)
        base = base_port if base_port is not None else free_base_port(n)
        tmp = tempfile.TemporaryDirectory(prefix="sitl_mock_")
        summary = Path(tmp.name) / "summary.json"
        cmd = [
            sys.executable,
            "-m",
            "sitl_mock",
            "--base-port",
            str(base),
            "--summary",
            str(summary),
        ]
        if mission is not None:
            cmd += ["--mission", str(mission)]
        else:
            cmd += ["--count", str(len(m.vehicles))]
        if tlog is not None:
            cmd += ["--tlog", str(tlog)]
        if fast:
            cmd.append("--fast")
        cmd += list(args)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        ids = [v.system_id for v in m.vehicles]
        self = cls(proc, base, len(m.vehicles), summary, tmp, ids)
        try:
            self._wait_ready(timeout)
        except BaseException:
            self.kill()
            raise
        return self

    def _wait_ready(self, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not self._ready.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > end:
                self._readers[1].join(1.0)
                err = " | ".join(self.stderr_lines[-5:])
                raise MockFleetError(f"mock fleet not ready within {timeout} s {err}".strip())

    @property
    def system_ids(self) -> list[int]:
        return list(self._ids)

    def url(self, system_id: int) -> str:
        """The MAVSDK URL on which vehicle ``system_id`` is heard."""
        if system_id not in self._ids:
            raise KeyError(f"no vehicle with system id {system_id}")
        return f"udpin://127.0.0.1:{self.base_port + system_id - 1}"

    @property
    def urls(self) -> list[str]:
        return [self.url(s) for s in self._ids]

    def stop(self, timeout: float = 10.0) -> dict[str, Any]:
        """SIGINT, wait, read the summary (idempotent)."""
        if self.summary is not None:
            return self.summary
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise MockFleetError(f"mock fleet did not stop within {timeout} s") from None
        self._close_pipes()
        try:
            self.summary = json.loads(self.summary_path.read_text())
        except (OSError, ValueError) as e:
            raise MockFleetError(f"no exit summary (exit code {self.proc.returncode}): {e}") from e
        finally:
            self._tmp.cleanup()
        return self.summary

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._close_pipes()
        self._tmp.cleanup()

    def _close_pipes(self) -> None:
        for t in self._readers:
            t.join(5.0)
        for pipe in (self.proc.stdout, self.proc.stderr):
            if pipe is not None:
                pipe.close()

    def __enter__(self) -> MockFleetProcess:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.stop()
        else:
            self.kill()


if TYPE_CHECKING or find_spec("pytest") is not None:  # the launcher must not need pytest
    import pytest

    @pytest.fixture
    def mock_fleet() -> Iterator[Callable[..., MockFleet]]:
        """A factory: ``fleet = mock_fleet(count=3, config=VehicleConfig.fast())``; every
        fleet started is stopped at teardown, and internal errors of a fleet fail the test."""
        started: list[MockFleet] = []

        def start(count: int | None = None, **kw: Any) -> MockFleet:
            f = MockFleet.start(count, **kw)
            started.append(f)
            return f

        yield start
        errors: list[str] = []
        for f in started:
            errors += f.stop()["errors"]
        if errors:
            raise MockFleetError(f"mock fleet errors: {errors}")
