"""Start a mock fleet from Python: in-process (:class:`MockFleet`) or as a subprocess
(:class:`~sitl_mock.process.MockFleetProcess`, re-exported here), on free ports.

In-process::

    with MockFleet.start(count=6, config=VehicleConfig.fast()) as fleet:   # or: async with
        urls = fleet.urls                      # ["udpin://127.0.0.1:P", ...] for MAVSDK
        fleet.state(1).mode                    # a VehicleSnapshot
        fleet.inject(2, link_loss=(fleet.time, fleet.time + 3.0))
    fleet.summary                              # the exit summary (dict), after the block

The fleet runs its own thread, so it keeps flying while the test's event loop waits on MAVSDK.
The pytest fixtures (``mock_fleet``, ``fast_fleet``) are in :mod:`sitl_mock.pytest_plugin`;
this module needs no pytest.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from types import TracebackType
from typing import Any

from sitl_mock.autopilot import Autopilot
from sitl_mock.faults import VehicleFaults
from sitl_mock.fleet import Fleet
from sitl_mock.link import LinkStats
from sitl_mock.mission import MockMission, fleet_layout
from sitl_mock.ports import MockFleetError, free_base_port
from sitl_mock.process import MockFleetProcess
from sitl_mock.referee import Contact
from sitl_mock.vehicle import VehicleConfig, VehicleSnapshot, autopilot_named

__all__ = [
    "AutopilotChoice",
    "MockFleet",
    "MockFleetError",
    "MockFleetProcess",
    "VehicleHandle",
    "free_base_port",
]


#: A flavour, by class or by name ("px4", "ardupilot").
AutopilotName = str | type[Autopilot]
#: One flavour for every vehicle, or one per system id (the others PX4).
AutopilotChoice = AutopilotName | Mapping[int, AutopilotName]


def _flavour(name: AutopilotName) -> type[Autopilot]:
    return autopilot_named(name) if isinstance(name, str) else name


def fleet_configs(
    system_ids: list[int],
    config: VehicleConfig | Mapping[int, VehicleConfig] | None,
    autopilot: AutopilotChoice | None,
    fast: bool,
) -> VehicleConfig | dict[int, VehicleConfig] | None:
    """Each vehicle's config from :meth:`MockFleet.start`'s arguments: ``config`` as given,
    its flavour replaced by ``autopilot``'s (its parameters kept: those the flavour does not
    know are ignored); without a config, the flavour's own (sped up with ``fast``)."""
    if autopilot is None and not fast:
        return config if not isinstance(config, Mapping) else dict(config)
    out: dict[int, VehicleConfig] = {}
    for sid in system_ids:
        base = config.get(sid) if isinstance(config, Mapping) else config
        name = autopilot.get(sid) if isinstance(autopilot, Mapping) else autopilot
        flavour = _flavour(name) if name is not None else (base.autopilot if base else None)
        if base is None:
            flavour = flavour or VehicleConfig().autopilot
            base = VehicleConfig.fast_for(flavour) if fast else VehicleConfig(autopilot=flavour)
        elif flavour is not None and flavour is not base.autopilot:
            base = replace(base, autopilot=flavour)
        out[sid] = base
    return out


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
        autopilot: AutopilotChoice | None = None,
        fast: bool = False,
    ) -> MockFleet:
        """Start ``count`` vehicles (or the mission's) on free ports unless ``base_port``.

        ``autopilot``: the firmware of every vehicle ("px4", "ardupilot", or a flavour class),
        or one per system id; ``fast``: sped-up vehicles of that firmware where no ``config``
        says otherwise (:meth:`~sitl_mock.vehicle.VehicleConfig.fast_for`).
        """
        m = fleet_layout(count, mission)
        config = fleet_configs([v.system_id for v in m.vehicles], config, autopilot, fast)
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
        """Set an autopilot parameter directly (as if loaded from the airframe file: no
        PARAM_SET, so no parameter race)."""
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
