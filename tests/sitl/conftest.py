"""The SITL suites' fixtures: is an autopilot of the wanted kind answering, where are the
launcher's pid files.

The suites run only with ``--sitl px4`` or ``--sitl ardupilot``, inside the launcher that
started the instances (see the README's test section); a plain ``pytest`` skips them.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink import mavutil

#: MAV_AUTOPILOT of each --sitl choice.
AUTOPILOT_IDS = {"px4": 12, "ardupilot": 3}
#: How long the probe listens for the first instance's heartbeat (s).
PROBE_S = 30.0


@pytest.fixture(scope="session")
def sitl(pytestconfig: pytest.Config) -> str:
    """The autopilot under test, once its first instance has been heard on 14540."""
    chosen: str = pytestconfig.getoption("--sitl")
    required: bool = pytestconfig.getoption("--sitl-required")
    url = "udpin:127.0.0.1:14540"
    link = mavutil.mavlink_connection(url, source_system=254)
    try:
        msg = None
        while True:
            msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=PROBE_S)
            if msg is None or msg.get_srcComponent() == 1:
                break
    finally:
        link.close()
    problem = None
    if msg is None:
        problem = f"no {chosen} heartbeat on {url} within {PROBE_S:g} s"
    elif msg.autopilot != AUTOPILOT_IDS[chosen]:
        problem = f"the vehicle on {url} is MAV_AUTOPILOT {msg.autopilot}, not {chosen}"
    if problem is not None:
        if required:
            pytest.fail(problem, pytrace=False)
        pytest.skip(problem)
    return chosen


@pytest.fixture(scope="session")
def sitl_root(pytestconfig: pytest.Config) -> Path:
    """The launcher's root (``--sitl-root``): its ``run/`` holds the instances' pid files."""
    root = pytestconfig.getoption("--sitl-root")
    if root is None or not (Path(root) / "run").is_dir():
        message = f"--sitl-root {root!r}: no run/ folder with the instances' pid files"
        if pytestconfig.getoption("--sitl-required"):
            pytest.fail(message, pytrace=False)
        pytest.skip(message)
    return Path(root)
