"""The SITL suites' fixtures: is an autopilot of the wanted kind answering, where are the
launcher's pid files, are PX4's instances healthy before each test.

The suites run only with ``--sitl px4`` or ``--sitl ardupilot``, inside the launcher that
started the instances (see the README's test section); a plain ``pytest`` skips them.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.sitl.support import restart_instances, sick_instances

#: MAV_AUTOPILOT of each --sitl choice.
AUTOPILOT_IDS = {"px4": 12, "ardupilot": 3}
#: How long the probe listens for the first instance's heartbeat (s).
PROBE_S = 30.0
#: PX4 SITL sends its GCS stream (SYS_STATUS among it) here from boot.
PX4_GCS_STREAM = "udpin:127.0.0.1:14550"
#: The PX4 instances the launcher's ``run 3`` starts (the SITL mission's vehicles).
PX4_SYSTEM_IDS = (1, 2, 3)
#: Before a test each instance must report every enabled sensor healthy this long (s),
#: within HEALTHY_WITHIN_S (a fresh start takes ~3.5 s; SIH's GPS drops out for ~2 s now
#: and then), or RESTARTED_WITHIN_S after a restart.
HEALTHY_STEADY_S = 2.0
HEALTHY_WITHIN_S = 20.0
RESTARTED_WITHIN_S = 40.0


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


@pytest.fixture
def px4_healthy(sitl: str, pytestconfig: pytest.Config) -> None:
    """Every PX4 instance's sensors healthy before the test (SYS_STATUS, listened to only).

    A PX4 SIH instance has been seen to lose its simulated compass and battery between two
    tests ("MAG #0 failed: TIMEOUT" right after a landing, then "No valid data from Compass
    0"), and refuse to arm from then on, failing every later test for a fault of the
    simulator. Such an instance is restarted with the launcher (``--sitl-launcher``; all of
    them, as the launcher starts them together) with a warning naming it; without the
    launcher, or if the fresh instances are not healthy either, the test fails saying so."""
    sick = sick_instances(
        PX4_GCS_STREAM, PX4_SYSTEM_IDS, within=HEALTHY_WITHIN_S, steady=HEALTHY_STEADY_S
    )
    if not sick:
        return
    what = _described(sick)
    launcher = pytestconfig.getoption("--sitl-launcher")
    if launcher is None:
        pytest.fail(
            f"PX4 SITL unhealthy before the test ({what}); no --sitl-launcher to restart it",
            pytrace=False,
        )
    warnings.warn(
        f"PX4 SITL unhealthy before the test ({what}): restarted its "
        f"{len(PX4_SYSTEM_IDS)} instances",
        stacklevel=1,
    )
    restart_instances(Path(launcher), len(PX4_SYSTEM_IDS))
    sick = sick_instances(
        PX4_GCS_STREAM, PX4_SYSTEM_IDS, within=RESTARTED_WITHIN_S, steady=HEALTHY_STEADY_S
    )
    if sick:
        pytest.fail(f"PX4 SITL still unhealthy after a restart ({_described(sick)})", pytrace=False)


def _described(sick: dict[int, list[str]]) -> str:
    """``system 3: 3D_MAG, BATTERY; …``"""
    return "; ".join(f"system {s}: {', '.join(names)}" for s, names in sick.items())
