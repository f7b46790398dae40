"""Reading a flight back from its .tlog, independently of the flight's own figures."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from pymavlink.dialects.v20.common import MAV_LANDED_STATE_ON_GROUND

from apf_mav.mission import Mission
from sitl_mock.pytest_plugin import FleetFactory
from tests.support.tlog import tlog_messages

__all__ = ["FleetFactory", "MissionFactory", "TlogFlight", "mode_of", "read_flight"]

#: ``short_mission(on_abort="hold", goal=[...])`` (the fixture): the path of a mission file.
MissionFactory = Callable[..., Path]


@dataclass
class TlogFlight:
    """Per system id: times (unix s) and ENU positions; the controller's events; setpoints."""

    times: dict[int, np.ndarray] = field(default_factory=dict)
    positions: dict[int, np.ndarray] = field(default_factory=dict)
    events: list[tuple[float, str]] = field(default_factory=list)
    setpoints: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)
    heartbeats: dict[int, list[tuple[float, int, int]]] = field(default_factory=dict)
    landed: dict[int, list[tuple[float, int]]] = field(default_factory=dict)
    vehicle_texts: list[tuple[float, str]] = field(default_factory=list)  # the autopilots'

    def event_time(self, prefix: str) -> float:
        for t, text in self.events:
            if text.startswith(prefix):
                return t
        raise AssertionError(f"no event {prefix!r} in {[e for _, e in self.events]}")

    def position_at(self, sid: int, t: float) -> np.ndarray:
        """The last position of ``sid`` received at or before ``t``."""
        times = self.times[sid]
        k = int(np.searchsorted(times, t, side="right")) - 1
        assert k >= 0, f"no position of {sid} before {t}"
        out: np.ndarray = self.positions[sid][k]
        return out

    def touchdown(self, sid: int) -> np.ndarray:
        """Where ``sid`` touched down: its position at the first MAV_LANDED_STATE_ON_GROUND
        after it was last in the air. Past that the vehicle stands, but PX4 SITL's estimate
        of it goes on wandering (0.3-0.4 m in the 2.5 s to disarm, measured), so the last
        position is not where it landed."""
        states = self.landed.get(sid, [])
        last_up = max((t for t, s in states if s != MAV_LANDED_STATE_ON_GROUND), default=None)
        assert last_up is not None, f"{sid} never reported a landed state in the air"
        down = [t for t, s in states if s == MAV_LANDED_STATE_ON_GROUND and t > last_up]
        assert down, f"{sid} never reported touching down"
        return self.position_at(sid, down[0])


def read_flight(path: Path, mission: Mission, controller: int = 245) -> TlogFlight:
    origin = mission.origin
    assert origin is not None
    out = TlogFlight()
    raw: dict[int, list[tuple[float, float, float, float]]] = {}
    text_parts: list[tuple[float, str]] = []
    for usec, msg in tlog_messages(path):
        t = usec * 1e-6
        sid = msg.get_srcSystem()
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT" and sid != controller:
            raw.setdefault(sid, []).append((t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3))
        elif kind == "STATUSTEXT" and sid == controller:
            text_parts.append((t, msg.text))
        elif kind == "STATUSTEXT":
            out.vehicle_texts.append((t, str(msg.text)))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and sid == controller:
            out.setpoints.setdefault(msg.target_system, []).append((t, msg.vx, msg.vy, msg.vz))
        elif kind == "HEARTBEAT" and sid != controller:
            out.heartbeats.setdefault(sid, []).append((t, msg.base_mode, msg.custom_mode))
        elif kind == "EXTENDED_SYS_STATE" and sid != controller:
            out.landed.setdefault(sid, []).append((t, msg.landed_state))
    # long events are split over several STATUSTEXTs of 50 characters
    merged: list[tuple[float, str]] = []
    for t, text in text_parts:
        if merged and len(merged[-1][1]) % 50 == 0 and t - merged[-1][0] < 1e-3:
            merged[-1] = (merged[-1][0], merged[-1][1] + text)
        else:
            merged.append((t, text))
    out.events = merged
    for sid, rows in raw.items():
        a = np.array(rows)
        o = origin
        e, n, u = pymap3d.geodetic2enu(a[:, 1], a[:, 2], a[:, 3], o.lat, o.lon, o.alt)
        out.times[sid] = a[:, 0]
        out.positions[sid] = np.column_stack([e, n, u])
    return out


def mode_of(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 6:
        return "OFFBOARD"
    if main != 4:
        return str(main)
    return {2: "TAKEOFF", 3: "HOLD", 5: "RTL", 6: "LAND"}.get(sub, f"{main}.{sub}")


def summary_vehicle(summary: dict[str, Any], sid: int) -> dict[str, Any]:
    for v in summary["vehicles"]:
        if v["system_id"] == sid:
            out: dict[str, Any] = v
            return out
    raise AssertionError(f"no vehicle {sid} in the mock summary")
