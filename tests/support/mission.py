"""A small, valid, flyable mission file shared by the mission and preflight tests.

Its line numbers are part of the tests' expectations: edit it and the expected messages
move with it. ``edit`` refuses a replacement that does not match exactly once, so a test
cannot silently stop exercising what it claims to.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from apf_mav.errors import MissionError
from apf_mav.mission import Mission

BASE = """\
version: 1
name: test
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
ground: 0.0
goal: [40, 40, 10]
vehicles:
  - {id: lead, role: leader, start: [0, 0, 5], home: [0, 0], system_id: 1}
  - id: f1
    role: follower
    start: [-3, 0, 5]
    home: [-3, 3]
    slot: {offset: [-3, 0, 0]}
    system_id: 2
  - id: f2
    role: follower
    start: [0, -3, 5]
    home: [3, 3]
    slot:
      distance: 3.0
      azimuth_deg: 90
      elevation_deg: 0
    system_id: 3
obstacles:
  - {type: cylinder, center: [20, 20], radius: 3.0, height: 30.0}
  - {type: cone, center: [10, 30], radius: 4.0, height: 20.0}
planner:
  method: robust
flight:
  on_arrival: land
  geofence: {min: [-20, -20, 0], max: [60, 60, 40]}
"""


def edit(text: str, *replacements: tuple[str, str]) -> str:
    """``text`` with each ``(old, new)`` applied; each ``old`` must occur exactly once."""
    for old, new in replacements:
        count = text.count(old)
        assert count == 1, f"{old!r} occurs {count} times in the mission text"
        text = text.replace(old, new)
    return text


def write(directory: Path, text: str, name: str = "mission.yaml") -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


def error(tmp_path: Path, text: str) -> str:
    """The one-line message loading ``text`` from a file gives, with the file's path cut."""
    path = write(tmp_path, text)
    with pytest.raises(MissionError) as info:
        Mission.from_yaml(path)
    message = str(info.value)
    assert "\n" not in message
    exc = info.value  # no chained traceback behind the one line
    assert exc.__cause__ is None and (exc.__context__ is None or exc.__suppress_context__)
    assert message.startswith(f"{path}:")
    return message[len(str(path)) :]
