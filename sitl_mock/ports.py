"""Free UDP ports on loopback for a fleet (used by the tests' fleets and by ``apf-mav fly
--mock``, which must not pull in the test tooling)."""

from __future__ import annotations

import random
import socket

#: Base ports are drawn from here: below Linux's ephemeral range (32768+), away from 14540/14550.
PORT_RANGE = (20000, 32000)


class MockFleetError(RuntimeError):
    """The mock fleet failed to start, stop, or ran into an internal error."""


def free_base_port(count: int, *, attempts: int = 200) -> int:
    """A base port P such that UDP ports P .. P+count-1 on 127.0.0.1 are all free now."""
    rng = random.Random()
    lo, hi = PORT_RANGE
    for _ in range(attempts):
        base = rng.randrange(lo, hi - count)
        socks: list[socket.socket] = []
        try:
            for port in range(base, base + count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise MockFleetError(f"no run of {count} free UDP ports found in {PORT_RANGE}")
