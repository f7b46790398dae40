"""The mock radio between companion computers: a UDP relay with latency, loss and partitions.

Every node (one companion process) sends its peer-bus datagrams to its own radio port
``IN`` and listens on ``OUT``; the radio delivers each datagram to every *other* node's
``OUT``, after ``latency`` (± ``jitter``) s, dropping each copy with probability ``loss``
(an injected, seeded RNG), and never across a partition::

    python -m sitl_mock.radio --node 25000:25100 --node 25001:25101 --node 25002:25102 \\
        --latency 0.2 --loss 0.2 --seed 1

It prints ``radio ready`` once every port is bound. Control lines on stdin, one JSON object
each, change it while it runs: ``{"partition": [[0], [1, 2]]}`` (node indexes; nodes in no
group are cut off from all), ``{"heal": true}``, ``{"loss": 0.1}``, ``{"latency": 0.3}``.
SIGINT or SIGTERM stops it; it then prints its counts as one JSON line (``radio stats``).

Only 127.0.0.1: the radio never leaves the machine. :class:`Radio` is the pure routing rule
(no clock, no sockets); :class:`RadioProcess` runs the radio as a subprocess for tests.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import random
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from types import TracebackType
from typing import IO, Any

__all__ = ["READY_LINE", "Radio", "RadioProcess", "main"]

READY_LINE = "radio ready"
STATS_PREFIX = "radio stats "
HOST = "127.0.0.1"


@dataclass
class Radio:
    """Who hears a datagram from node ``src``, and after how long.

    ``groups[k]`` is node k's partition group (None: one group for all; -1: cut off)."""

    n: int
    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    rng: random.Random = field(default_factory=lambda: random.Random(0))
    groups: list[int] | None = None
    sent: list[int] = field(init=False)
    delivered: list[int] = field(init=False)
    lost: list[int] = field(init=False)
    cut: list[int] = field(init=False)

    def __post_init__(self) -> None:
        self.sent = [0] * self.n
        self.delivered = [0] * self.n  # per receiving node
        self.lost = [0] * self.n
        self.cut = [0] * self.n

    def partition(self, parts: Sequence[Sequence[int]]) -> None:
        """Split the nodes into ``parts``; a node in none of them hears no one."""
        groups = [-1] * self.n
        for g, part in enumerate(parts):
            for k in part:
                if not 0 <= k < self.n:
                    raise ValueError(f"partition: node {k} out of 0..{self.n - 1}")
                groups[k] = g
        self.groups = groups

    def heal(self) -> None:
        self.groups = None

    def _linked(self, a: int, b: int) -> bool:
        if self.groups is None:
            return True
        return self.groups[a] >= 0 and self.groups[a] == self.groups[b]

    def route(self, src: int) -> list[tuple[float, int]]:
        """(delay s, destination) of every copy of one datagram from ``src`` that gets
        through."""
        self.sent[src] += 1
        out = []
        for dst in range(self.n):
            if dst == src:
                continue
            if not self._linked(src, dst):
                self.cut[dst] += 1
                continue
            if self.loss > 0.0 and self.rng.random() < self.loss:
                self.lost[dst] += 1
                continue
            delay = self.latency
            if self.jitter > 0.0:
                delay = max(0.0, delay + self.rng.uniform(-self.jitter, self.jitter))
            self.delivered[dst] += 1
            out.append((delay, dst))
        return out

    def control(self, line: str) -> None:
        """One control line (see the module)."""
        cmd = json.loads(line)
        if not isinstance(cmd, dict):
            raise ValueError(f"control: expected a JSON object, got {line.strip()!r}")
        if "partition" in cmd:
            self.partition(cmd["partition"])
        if cmd.get("heal"):
            self.heal()
        if "loss" in cmd:
            self.loss = float(cmd["loss"])
        if "latency" in cmd:
            self.latency = float(cmd["latency"])

    def stats(self) -> dict[str, Any]:
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "lost": self.lost,
            "cut": self.cut,
        }


class _Node(asyncio.DatagramProtocol):
    def __init__(self, relay: _Relay, index: int) -> None:
        self.relay = relay
        self.index = index

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.relay.forward(self.index, data)

    def error_received(self, exc: Exception) -> None:
        pass  # a node not listening (yet, or any more): the radio goes on


class _Relay:
    def __init__(self, radio: Radio, outs: Sequence[int]) -> None:
        self.radio = radio
        self.outs = list(outs)
        self.transports: list[asyncio.DatagramTransport] = []
        self.loop = asyncio.get_running_loop()

    def forward(self, src: int, data: bytes) -> None:
        for delay, dst in self.radio.route(src):
            if delay <= 0.0:
                self._send(src, dst, data)
            else:
                self.loop.call_later(delay, self._send, src, dst, data)

    def _send(self, src: int, dst: int, data: bytes) -> None:
        with contextlib.suppress(OSError):
            self.transports[src].sendto(data, (HOST, self.outs[dst]))


async def run(radio: Radio, nodes: Sequence[tuple[int, int]]) -> None:
    """Relay until cancelled (SIGINT/SIGTERM in :func:`main`)."""
    relay = _Relay(radio, [out for _, out in nodes])
    loop = asyncio.get_running_loop()
    try:
        for k, (port_in, _) in enumerate(nodes):
            transport, _ = await loop.create_datagram_endpoint(
                partial(_Node, relay, k), local_addr=(HOST, port_in)
            )
            relay.transports.append(transport)
        print(READY_LINE, flush=True)
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)

        def control() -> None:
            for line in sys.stdin:
                if line.strip():
                    loop.call_soon_threadsafe(_control, radio, line)

        threading.Thread(target=control, daemon=True).start()
        await stop.wait()
    finally:
        for t in relay.transports:
            t.close()


def _control(radio: Radio, line: str) -> None:
    try:
        radio.control(line)
        print(f"radio control: {line.strip()}", flush=True)
    except (ValueError, TypeError, KeyError) as e:
        print(f"radio control {line.strip()!r}: {e}", file=sys.stderr, flush=True)


def _node(text: str) -> tuple[int, int]:
    a, sep, b = text.partition(":")
    if not sep or not a.isdigit() or not b.isdigit():
        raise argparse.ArgumentTypeError(f"expected IN:OUT ports, got {text!r}")
    return int(a), int(b)


def main(argv: Sequence[str] | None = None) -> int:
    doc = (__doc__ or "").split("\n")[0]
    p = argparse.ArgumentParser(prog="python -m sitl_mock.radio", description=doc)
    p.add_argument("--node", type=_node, action="append", required=True, metavar="IN:OUT")
    p.add_argument("--latency", type=float, default=0.0, help="seconds each copy is late")
    p.add_argument("--jitter", type=float, default=0.0, help="± seconds on the latency")
    p.add_argument("--loss", type=float, default=0.0, help="probability a copy is lost")
    p.add_argument("--seed", type=int, default=0, help="the loss and jitter RNG's seed")
    args = p.parse_args(argv)
    if not 0.0 <= args.loss <= 1.0:
        p.error(f"--loss {args.loss}: must be in [0, 1]")
    if args.latency < 0 or args.jitter < 0:
        p.error("--latency and --jitter must be >= 0")
    radio = Radio(
        len(args.node), args.latency, args.jitter, args.loss, random.Random(args.seed)
    )
    try:
        asyncio.run(run(radio, args.node))
    except OSError as e:
        print(f"radio: {e}", file=sys.stderr)
        return 1
    print(STATS_PREFIX + json.dumps(radio.stats()), flush=True)
    return 0


class RadioProcess:
    """``python -m sitl_mock.radio`` as a subprocess: ``with RadioProcess.start(nodes, ...)
    as radio: radio.partition([[0], [1, 2]]) ...``; :meth:`stop` gives its counts."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self.errors: list[str] = []
        self._ready = threading.Event()
        self.stats: dict[str, Any] | None = None
        self._readers = [
            threading.Thread(target=self._drain, args=(pipe, lines), daemon=True)
            for pipe, lines in ((proc.stdout, self.lines), (proc.stderr, self.errors))
        ]
        for t in self._readers:
            t.start()

    def _drain(self, pipe: IO[str] | None, lines: list[str]) -> None:
        if pipe is None:
            return
        for line in pipe:
            lines.append(line.rstrip("\n"))
            if line.startswith(READY_LINE):
                self._ready.set()

    @classmethod
    def start(
        cls,
        nodes: Sequence[tuple[int, int]],
        *,
        latency: float = 0.0,
        jitter: float = 0.0,
        loss: float = 0.0,
        seed: int = 0,
        timeout: float = 20.0,
    ) -> RadioProcess:
        cmd = [sys.executable, "-m", "sitl_mock.radio"]
        for a, b in nodes:
            cmd += ["--node", f"{a}:{b}"]
        cmd += ["--latency", str(latency), "--jitter", str(jitter)]
        cmd += ["--loss", str(loss), "--seed", str(seed)]
        proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        radio = cls(proc)
        if not radio._ready.wait(timeout):
            radio.stop()
            tail = "; ".join(radio.errors[-3:])
            raise RuntimeError(f"the radio did not start within {timeout:g} s: {tail}")
        return radio

    def send(self, command: dict[str, Any]) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(command) + "\n")
        self.proc.stdin.flush()

    def partition(self, parts: Sequence[Sequence[int]]) -> None:
        self.send({"partition": [list(p) for p in parts]})

    def heal(self) -> None:
        self.send({"heal": True})

    def stop(self, timeout: float = 10.0) -> dict[str, Any] | None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for t in self._readers:
            t.join(5.0)
        for pipe in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if pipe is not None:
                with contextlib.suppress(OSError):
                    pipe.close()
        for line in self.lines:
            if line.startswith(STATS_PREFIX):
                self.stats = json.loads(line[len(STATS_PREFIX) :])
        return self.stats

    def __enter__(self) -> RadioProcess:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


if __name__ == "__main__":
    sys.exit(main())
