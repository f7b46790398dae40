"""Against real PX4 v1.16 SITL: one ``apf-mav fly --vehicle`` process per PX4 instance,
each with its own MAVSDK connection to its own instance only, the peers over loopback UDP.

Run inside the launcher (after or instead of ``test_px4.py``, never beside it)::

    px4-sitl run 3 -- .venv/bin/python -m pytest -q tests/sitl/test_px4_onboard.py \\
        --sitl px4 --sitl-root "$(px4-sitl root)"
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.sitl.support import fly_onboard
from tests.sitl.test_px4 import MISSION, MISSION_PATH

pytestmark = [
    pytest.mark.sitl("px4"),
    pytest.mark.timeout(480),
    pytest.mark.usefixtures("px4_healthy"),
]


def test_three_companion_processes_fly_the_formation(sitl: str, tmp_path: Path) -> None:
    """Every process exits 0; the formation at the goal, each vehicle landed at its own home
    (:func:`~tests.sitl.support.fly_onboard`)."""
    fly_onboard(MISSION_PATH, MISSION, tmp_path)
