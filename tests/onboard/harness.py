"""One process per vehicle: the mock fleet (its own process, recording the truth in a .tlog),
the mock radio between the companions, and one ``apf-mav fly MISSION --vehicle ID``
process per vehicle, each connected to its own mock autopilot only."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apf_mav.mission import Mission
from sitl_mock.ports import free_base_port
from sitl_mock.process import MockFleetProcess
from sitl_mock.radio import RadioProcess
from tests.flight.helpers import TlogFlight, read_flight
from tests.support.paths import ROOT


@dataclass
class Companion:
    """One vehicle's ``apf-mav fly --vehicle`` process and where its output goes."""

    vehicle: str
    proc: subprocess.Popen[bytes]
    out: Path
    logs: Path

    @property
    def output(self) -> str:
        return self.out.read_text(errors="replace") if self.out.exists() else ""

    def tlog(self) -> Path:
        (path,) = self.logs.glob("*.tlog")
        return path


@dataclass
class OnboardFleet:
    """The processes of one onboard flight; :meth:`start` launches them all."""

    mission: Mission
    path: Path
    mock: MockFleetProcess
    radio: RadioProcess
    companions: list[Companion]
    truth: Path  # the mock's .tlog: every packet its vehicles sent and got
    summary: dict[str, Any] | None = None
    codes: dict[str, int] = field(default_factory=dict)

    @classmethod
    def start(
        cls,
        path: Path,
        tmp: Path,
        *,
        latency: float = 0.0,
        jitter: float = 0.0,
        loss: float = 0.0,
        seed: int = 1,
        fast: bool = True,
    ) -> OnboardFleet:
        mission = Mission.from_yaml(path)
        n = len(mission.vehicles)
        truth = tmp / "mock.tlog"
        mock = MockFleetProcess.start(mission=path, fast=fast, tlog=truth, new_session=True)
        base = free_base_port(2 * n)
        nodes = [(base + k, base + n + k) for k in range(n)]
        radio = RadioProcess.start(nodes, latency=latency, jitter=jitter, loss=loss, seed=seed)
        companions = []
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        for k, v in enumerate(mission.vehicles):
            logs = tmp / v.id
            logs.mkdir()
            out = tmp / f"{v.id}.out"
            cmd = [
                sys.executable, "-m", "apf_mav.cli", "fly", str(path), "--vehicle", v.id,
                "--connect", f"{v.id}={mock.url(v.system_id)}",
                "--bus", f"udpin://127.0.0.1:{nodes[k][1]}",
                "--peers", f"udpout://127.0.0.1:{nodes[k][0]}",
                "--no-live", "--log", str(logs),
            ]  # fmt: skip
            with out.open("wb") as f:
                proc = subprocess.Popen(
                    ["nice", "-n", "19", *cmd], stdout=f, stderr=subprocess.STDOUT, cwd=ROOT,
                    env=env, start_new_session=True,
                )  # fmt: skip
            companions.append(Companion(v.id, proc, out, logs))
        return cls(mission, path, mock, radio, companions, truth)

    def companion(self, vehicle: str) -> Companion:
        (c,) = [c for c in self.companions if c.vehicle == vehicle]
        return c

    def wait(self, timeout: float) -> dict[str, int]:
        """Every companion's exit code (-9: still running at the timeout, then killed)."""
        end = time.monotonic() + timeout
        for c in self.companions:
            try:
                self.codes[c.vehicle] = c.proc.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.send_signal(signal.SIGINT)
                try:
                    c.proc.wait(30)
                except subprocess.TimeoutExpired:
                    c.proc.kill()
                    c.proc.wait()
                self.codes[c.vehicle] = -9
        return self.codes

    def stop(self) -> dict[str, Any] | None:
        for c in self.companions:
            if c.proc.poll() is None:
                c.proc.kill()
                c.proc.wait()
        self.radio.stop()
        self.summary = self.mock.stop(missing_ok=True)
        return self.summary

    def outputs(self) -> str:
        """Every companion's output, for an assertion's message (the last lines of each)."""
        return "\n".join(
            f"--- {c.vehicle} ({self.codes.get(c.vehicle)})\n" + c.output[-2500:]
            for c in self.companions
        )

    def read_truth(self) -> TlogFlight:
        """The flight as the mock's vehicles flew it."""
        return read_flight(self.truth, self.mission)
