"""``python -m sitl_mock`` as a subprocess: launch on free ports, wait for it, stop it.

For launchers (``apf-mav fly --mock``) and tests alike; imports no test tooling. The fleet's
CPU is then not the caller's, and control is by command-line flags (faults included) and
signals::

    with MockFleetProcess.start(mission="m.yaml", args=["--fast"]) as fleet:
        urls = fleet.urls                  # ["udpin://127.0.0.1:P", ...] for MAVSDK
        ...
        summary = fleet.stop()             # SIGINT, then the exit summary (JSON) the fleet
                                           # wrote to the --summary file the launcher passes

Or in two steps, to do something between launch and ready::

    fleet = MockFleetProcess.launch(mission=path, new_session=True)
    fleet.wait_ready(20.0)                 # MockFleetError naming why, if it does not come
    ...
    summary = fleet.stop(missing_ok=True)  # None where the fleet left no summary

Both output pipes are drained by threads for the whole run (a fleet blocked on a full pipe
would stop flying) into :attr:`MockFleetProcess.stdout_lines` and
:attr:`MockFleetProcess.stderr_lines`.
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
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, overload

from sitl_mock.mission import MissionError, fleet_layout
from sitl_mock.ports import MockFleetError, free_base_port

__all__ = ["READY_PREFIX", "MockFleetProcess"]

#: The fleet's stdout line once every vehicle is ready.
READY_PREFIX = "sitl_mock ready"
#: How many of the fleet's last stderr lines an error quotes.
ERROR_TAIL = 5
#: Seconds to wait for the pipe readers once the process is gone.
READER_JOIN_S = 5.0


class MockFleetProcess:
    """A running ``python -m sitl_mock``; build it with :meth:`launch` or :meth:`start`.

    Attributes
    ----------
    proc : the subprocess.
    base_port : vehicle s is heard on ``udpin://127.0.0.1:base_port + s - 1``.
    count : number of vehicles.
    ready_line : the fleet's ready line, once it came ("" before).
    stdout_lines, stderr_lines : everything it printed so far (stdout: the ready line, then the
        exit summary as a table; stderr: its log of referee contacts and errors).
    summary : the full exit summary, once :meth:`stop` read it from the fleet's
        ``--summary`` file.
    """

    def __init__(
        self,
        proc: subprocess.Popen[str],
        base_port: int,
        system_ids: Sequence[int],
        summary_path: Path,
        tmp: tempfile.TemporaryDirectory[str],
    ) -> None:
        self.proc = proc
        self.base_port = base_port
        self._ids = list(system_ids)
        self.count = len(self._ids)
        self.summary_path = summary_path
        self.summary: dict[str, Any] | None = None
        self.ready_line = ""
        self.stdout_lines: list[str] = []
        self.stderr_lines: list[str] = []
        self._ready = threading.Event()
        self._tmp = tmp
        self._stopped = False
        self._failure = "no exit summary"
        """Why :attr:`summary` is None after a stop."""
        self._readers = [
            threading.Thread(target=self._drain, args=(proc.stdout, self.stdout_lines, True)),
            threading.Thread(target=self._drain, args=(proc.stderr, self.stderr_lines, False)),
        ]
        for t in self._readers:
            t.daemon = True
            t.start()

    def _drain(self, pipe: IO[str] | None, lines: list[str], watch_ready: bool) -> None:
        if pipe is None:
            return
        for line in pipe:
            lines.append(line.rstrip("\n"))
            if watch_ready and not self._ready.is_set() and line.startswith(READY_PREFIX):
                self.ready_line = line.strip()
                self._ready.set()

    # ------------------------------------------------------------------ starting
    @classmethod
    def launch(
        cls,
        count: int | None = None,
        *,
        mission: str | Path | None = None,
        base_port: int | None = None,
        args: Sequence[str] = (),
        tlog: str | Path | None = None,
        fast: bool = False,
        new_session: bool = False,
        autopilot: str | Mapping[int, str] | None = None,
    ) -> MockFleetProcess:
        """Start the fleet and return at once (see :meth:`wait_ready`).

        Parameters
        ----------
        count : number of vehicles (system ids 1..count) without a mission; with one, it must
            match the mission's.
        mission : mission YAML: the vehicles' system ids, homes and the obstacles.
        base_port : first UDP port; by default a free run of ports is picked.
        args : more ``python -m sitl_mock`` flags (``--fast``, faults, ``--param``...).
        tlog : record every packet to this .tlog.
        fast : sped-up vehicles (``--fast``).
        autopilot : every vehicle's firmware ("px4", "ardupilot"), or one per system id
            (``--autopilot``).
        new_session : run the fleet in its own session, so that the terminal's Ctrl-C does
            not reach it: the caller stops it after landing its vehicles.

        Raises
        ------
        MockFleetError : the mission cannot be read, or no free ports were found.
        """
        try:
            m = fleet_layout(count, mission)
        except MissionError as e:
            raise MockFleetError(f"mock fleet: {e}") from e
        ids = [v.system_id for v in m.vehicles]
        base = base_port if base_port is not None else free_base_port(max(ids))
        tmp = tempfile.TemporaryDirectory(prefix="sitl_mock_")
        summary = Path(tmp.name) / "summary.json"
        cmd = [sys.executable, "-m", "sitl_mock", "--base-port", str(base)]
        cmd += ["--summary", str(summary)]
        if mission is not None:
            cmd += ["--mission", str(mission)]
        else:
            cmd += ["--count", str(len(ids))]
        if tlog is not None:
            cmd += ["--tlog", str(tlog)]
        if fast:
            cmd.append("--fast")
        if isinstance(autopilot, str):
            cmd += ["--autopilot", autopilot]
        elif autopilot is not None:
            for sid, name in autopilot.items():
                cmd += ["--autopilot", f"{sid}={name}"]
        cmd += list(args)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        try:
            proc = subprocess.Popen(
                cmd,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
                start_new_session=new_session,
            )
        except BaseException:
            tmp.cleanup()
            raise
        return cls(proc, base, ids, summary, tmp)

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
        new_session: bool = False,
        timeout: float = 20.0,
        autopilot: str | Mapping[int, str] | None = None,
    ) -> MockFleetProcess:
        """:meth:`launch`, then :meth:`wait_ready`; the process is killed if it is not ready."""
        self = cls.launch(
            count,
            mission=mission,
            base_port=base_port,
            args=args,
            tlog=tlog,
            fast=fast,
            new_session=new_session,
            autopilot=autopilot,
        )
        try:
            self.wait_ready(timeout)
        except BaseException:
            self.kill()
            raise
        return self

    def wait_ready(self, timeout: float = 20.0) -> None:
        """Block until the fleet printed its ready line.

        Raises
        ------
        MockFleetError : it exited first, or did not get ready within ``timeout`` s; the
            message quotes the last lines of its stderr.
        """
        end = time.monotonic() + timeout
        while not self._ready.wait(0.05):
            code = self.proc.poll()
            if code is not None or time.monotonic() > end:
                self._readers[1].join(1.0)
                if code is not None:
                    why = f"mock fleet exited (code {code}) before it was ready"
                else:
                    why = f"mock fleet not ready within {timeout:g} s"
                err = " | ".join(self.stderr_lines[-ERROR_TAIL:])
                raise MockFleetError(f"{why}: {err}" if err else why)

    # ------------------------------------------------------------------ addresses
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

    # ------------------------------------------------------------------ stopping
    @overload
    def stop(self, timeout: float = ..., *, missing_ok: Literal[False] = ...) -> dict[str, Any]: ...
    @overload
    def stop(self, timeout: float = ..., *, missing_ok: bool) -> dict[str, Any] | None: ...

    def stop(self, timeout: float = 10.0, *, missing_ok: bool = False) -> dict[str, Any] | None:
        """SIGINT, wait up to ``timeout`` s (then kill), read the exit summary. Idempotent.

        The fleet exits 130 on the SIGINT, having written its summary file first.

        Raises
        ------
        MockFleetError : the fleet did not stop in time or left no readable summary, unless
            ``missing_ok``: then the result is None.
        """
        if not self._stopped:
            self._stop(timeout)
        if self.summary is None and not missing_ok:
            raise MockFleetError(self._failure)
        return self.summary

    def _stop(self, timeout: float) -> None:
        self._stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            self._failure = f"mock fleet did not stop within {timeout:g} s"
            return
        self._close_pipes()
        try:
            self.summary = json.loads(self.summary_path.read_text())
        except (OSError, ValueError) as e:
            self._failure = f"no exit summary (exit code {self.proc.returncode}): {e}"
        finally:
            self._tmp.cleanup()

    def kill(self) -> None:
        """SIGKILL, without a summary (idempotent)."""
        if not self._stopped:
            self._stopped = True
            self._failure = "mock fleet was killed"
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._close_pipes()
        self._tmp.cleanup()

    def _close_pipes(self) -> None:
        for t in self._readers:
            t.join(READER_JOIN_S)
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
