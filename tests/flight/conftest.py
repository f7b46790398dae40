"""Fixtures of the flight tests: short missions written to tmp_path, the README's flight
started in the background (the mock fleets come from sitl_mock's pytest plugin).

Every flight here is real: MAVSDK 4 over UDP loopback to ``sitl_mock`` vehicles, on free
ports (never PX4's defaults).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.flight.helpers import MissionFactory
from tests.support.paths import ROOT

#: A short mission: a leader and two followers, 10 m to the goal, one obstacle beside the
#: way. Overrides are merged into ``flight:`` (and ``**top`` into the document).
SHORT: dict[str, Any] = {
    "version": 1,
    "name": "short",
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
    "ground": 0.0,
    "goal": [10.0, 6.0, 5.0],
    "vehicles": [
        {"id": "leader", "role": "leader", "start": [0, 0, 4], "home": [0, 0],
         "system_id": 1, "connection": "mock"},
        {"id": "f1", "role": "follower", "start": [-3, 0, 4], "home": [-3, 0],
         "slot": {"offset": [-3, 0, 0]}, "system_id": 2, "connection": "mock"},
        {"id": "f2", "role": "follower", "start": [0, -3, 4], "home": [0, -3],
         "slot": {"offset": [0, -3, 0]}, "system_id": 3, "connection": "mock"},
    ],
    "obstacles": [{"type": "cylinder", "center": [5.0, 8.0], "radius": 1.0, "height": 20.0}],
    "flight": {"on_arrival": "land", "on_abort": "land", "arrival_hold_s": 1.0},
}  # fmt: skip


@pytest.fixture
def short_mission(tmp_path: Path) -> MissionFactory:
    """``short_mission(on_abort="hold", goal=[...])``: the path of a short mission file."""

    def make(name: str = "short", vehicles: list[dict[str, Any]] | None = None,
             **overrides: Any) -> Path:  # fmt: skip
        doc = yaml.safe_load(yaml.safe_dump(SHORT))
        doc["name"] = name
        if vehicles is not None:
            doc["vehicles"] = vehicles
        for key, value in overrides.items():
            if (key in doc and not isinstance(doc[key], dict)) or key in ("origin",):
                doc[key] = value
            else:
                doc["flight"][key] = value
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return path

    return make


# --- the full-formation flight, started when collection ends ------------------------------
# ``apf-mav fly missions/formation.yaml`` — exactly the README's command, on the mock's
# default airframe (not --mock-fast, whose quicker response once hid obstacle grazes) —
# takes about four minutes of real time at the mission's own 3 m/s but little CPU (a
# 6-vehicle flight: ~10 % of a core for the controller, less for the mock), so it is launched
# as soon as pytest knows it will run, and flies while the shorter tests run; its test (last
# in file order) then waits for it and checks it. It is the same subprocess, command line and
# assertions as when the test runs alone.

E2E_TEST = "test_fly_formation_end_to_end"


class BackgroundFlight:
    """The e2e CLI flight as a subprocess, with its own log folder."""

    def __init__(self) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="apf_mav_e2e_")
        self.logs = Path(self._tmp.name)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "apf_mav.cli", "fly", str(ROOT / "missions" / "formation.yaml"),
             "--mock", "--log", str(self.logs), "--no-live"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip

    def result(self, timeout: float) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out, err

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)  # the flight lands, the mock stops
            try:
                self.proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        self._tmp.cleanup()


_background: list[BackgroundFlight] = []


def pytest_collection_finish(session: pytest.Session) -> None:
    if any(item.name == E2E_TEST for item in session.items) and not _background:
        _background.append(BackgroundFlight())


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    while _background:
        _background.pop().close()


@pytest.fixture
def formation_flight() -> BackgroundFlight:
    """The e2e flight (started at collection, or now if it was not)."""
    if not _background:
        _background.append(BackgroundFlight())
    return _background[0]
