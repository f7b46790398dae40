"""Run inside a fresh network namespace (``unshare -n``): two companions on a veth pair's
network, each publishing to the broadcast address only; prints what each heard as JSON."""

from __future__ import annotations

import asyncio
import json
import subprocess

from apf_mav.mission import Origin
from apf_mav.onboard.bus import OwnReport, PeerBus, Phase

ORIGIN = Origin(lat=47.397742, lon=8.545594, alt=488.0)
SETUP = [
    "ip link set lo up",
    "ip link add v0 type veth peer name v1",
    "ip addr add 10.77.0.1/24 brd + dev v0",
    "ip addr add 10.77.0.2/24 brd + dev v1",
    "ip link set v0 up",
    "ip link set v1 up",
]


def setup() -> None:
    for cmd in SETUP:
        subprocess.run(cmd.split(), check=True)


async def main() -> None:
    peers = ["udpbcast://10.77.0.255:14600"]
    a_rep = OwnReport(Phase.AT_START, True, 2, (47.3978, 8.5457, 496.0), (0.0, 0.0, 0.0))
    b_rep = OwnReport(Phase.MISSION, True, 2, (47.3979, 8.5458, 497.0), (0.0, 0.0, 0.0))
    a = PeerBus(1, [2, 3], ORIGIN, "udpin://0.0.0.0:14600", peers, 0.05, lambda: a_rep, 1.0)
    b = PeerBus(2, [1, 3], ORIGIN, "udpin://0.0.0.0:14600", peers, 0.05, lambda: b_rep, 1.0)
    async with a, b:
        await asyncio.sleep(0.5)
    print(json.dumps({
        "a_heard": {str(k): int(v) for k, v in a.table.phases.items()},
        "b_heard": {str(k): int(v) for k, v in b.table.phases.items()},
        "a_ignored": a.decoder.ignored, "b_ignored": b.decoder.ignored,
        "sent": [a.sent, b.sent], "send_errors": [a.send_errors, b.send_errors],
    }))  # fmt: skip


if __name__ == "__main__":
    setup()
    asyncio.run(main())
