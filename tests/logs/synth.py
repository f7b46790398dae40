"""Synthetic MAVProxy-style .tlogs with known contents, written with pymavlink only.

Each record is ``struct.pack(">Q", usec) + packet`` (what MAVProxy's and QGroundControl's
loggers write), one pymavlink encoder per (system, component), MAVLink 2. Positions are
given in ENU metres at ``ORIGIN`` and encoded as GLOBAL_POSITION_INT exactly as an autopilot
does (degrees × 1e7, millimetres, cm/s — integers), so what a reader gets back is quantised;
:func:`decoded` gives the position a correct reader must return for a given ENU point.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavlink

ORIGIN = (47.397742, 8.545594, 488.0)
#: 2023-11-14 22:13:20 UTC in µs: a plausible wall-clock start.
T0_USEC = 1_700_000_000_000_000
PX4 = mavlink.MAV_AUTOPILOT_PX4
OFFBOARD = 6 << 16
HOLD = (4 << 16) | (3 << 24)
TAKEOFF = (4 << 16) | (2 << 24)
CONTROLLER = 245


def geodetic(enu: Sequence[float]) -> tuple[int, int, int]:
    """(lat e7, lon e7, alt mm) of an ENU point at ORIGIN, as GLOBAL_POSITION_INT has them."""
    lat, lon, alt = pymap3d.enu2geodetic(float(enu[0]), float(enu[1]), float(enu[2]), *ORIGIN)
    return round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(alt) * 1e3)


def decoded(enu: Sequence[float]) -> np.ndarray:
    """The ENU point a reader recovers from the quantised GLOBAL_POSITION_INT of ``enu``."""
    lat, lon, alt = geodetic(enu)
    e, n, u = pymap3d.geodetic2enu(lat / 1e7, lon / 1e7, alt / 1e3, *ORIGIN)
    return np.array([e, n, u], dtype=float)


class TlogBuilder:
    """Collect records (time in seconds from T0_USEC) and write them in insertion order."""

    def __init__(self) -> None:
        self.records: list[bytes] = []
        self._enc: dict[tuple[int, int], Any] = {}

    def add(self, t: float, msg: Any, system: int, component: int = 1) -> None:
        enc = self._enc.get((system, component))
        if enc is None:
            enc = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
            self._enc[(system, component)] = enc
        packet: bytes = msg.pack(enc)
        enc.seq = (enc.seq + 1) & 0xFF
        self.records.append(struct.pack(">Q", T0_USEC + round(t * 1e6)) + packet)

    # -- what vehicles send ------------------------------------------------------------------
    def position(
        self, t: float, system: int, enu: Sequence[float], vel_enu: Sequence[float]
    ) -> None:
        lat, lon, alt = geodetic(enu)
        ve, vn, vu = vel_enu
        msg = mavlink.MAVLink_global_position_int_message(
            int((t + 100.0) * 1000), lat, lon, alt, round(enu[2] * 1000),
            round(vn * 100), round(ve * 100), round(-vu * 100), 0,
        )  # fmt: skip
        self.add(t, msg, system)

    def heartbeat(self, t: float, system: int, custom_mode: int, armed: bool) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if armed else 0)
        msg = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, PX4, base, custom_mode, mavlink.MAV_STATE_ACTIVE, 3
        )
        self.add(t, msg, system)

    def home(self, t: float, system: int, enu: Sequence[float]) -> None:
        lat, lon, alt = geodetic(enu)
        msg = mavlink.MAVLink_home_position_message(
            lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0
        )
        self.add(t, msg, system)

    def landed(self, t: float, system: int, state: int) -> None:
        self.add(t, mavlink.MAVLink_extended_sys_state_message(0, state), system)

    # -- what the controller sends -------------------------------------------------------
    def setpoint(self, t: float, target: int, vel_enu: Sequence[float]) -> None:
        ve, vn, vu = (float(x) for x in vel_enu)
        msg = mavlink.MAVLink_set_position_target_local_ned_message(
            int((t + 100.0) * 1000), target, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x9C7,
            0.0, 0.0, 0.0, vn, ve, -vu, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
        self.add(t, msg, CONTROLLER, 191)

    def debug_vect(self, t: float, name: str, xyz: Sequence[float]) -> None:
        msg = mavlink.MAVLink_debug_vect_message(
            name.encode(), int((t + 100.0) * 1e6), float(xyz[0]), float(xyz[1]), float(xyz[2])
        )
        self.add(t, msg, CONTROLLER, 191)

    def named_value(self, t: float, name: str, value: float) -> None:
        msg = mavlink.MAVLink_named_value_float_message(
            int((t + 100.0) * 1000), name.encode(), value
        )
        self.add(t, msg, CONTROLLER, 191)

    def statustext(self, t: float, text: str, system: int = CONTROLLER) -> None:
        msg = mavlink.MAVLink_statustext_message(6, text.encode(), 0, 0)
        self.add(t, msg, system, 191 if system == CONTROLLER else 1)

    def bytes(self) -> bytes:
        return b"".join(self.records)

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_bytes(self.bytes())
        return p


#: The straight-line scenario's mission (hand-computed expectations in test_replay_synthetic).
LINE_MISSION: dict[str, Any] = {
    "version": 1,
    "name": "line",
    "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": ORIGIN[2]},
    "ground": 0.0,
    "goal": [40.0, 0.0, 10.0],
    "vehicles": [
        {"id": "lead", "role": "leader", "start": [0, 0, 10], "system_id": 1},
        {
            "id": "wing",
            "role": "follower",
            "start": [0, -4, 10],
            "slot": {"offset": [0, -4, 0]},
            "system_id": 2,
        },
    ],
    "obstacles": [{"type": "cylinder", "center": [20.0, 5.0], "radius": 2.0, "height": 30.0}],
    "flight": {"goal_tolerance": 0.5, "slot_tolerance": 1.0},
}

LINE_SPEED = 2.0  # m/s east
LINE_DURATION = 20.0  # s
LINE_RATE = 10.0  # Hz
WING_Y = -4.5  # the wing flies 0.5 m south of its slot


def line_log() -> TlogBuilder:
    """Leader east along y = 0 from x = 0 to 40 at 2 m/s, 10 Hz; the wing along y = −4.5
    (0.5 m off its slot); both armed throughout, OFFBOARD for the first 10 s then HOLD;
    the controller's diagnostics alongside."""
    b = TlogBuilder()
    b.home(0.0, 1, (0.0, 0.0, 0.0))
    b.home(0.0, 2, (0.0, -4.5, 0.0))
    steps = round(LINE_DURATION * LINE_RATE)
    for k in range(steps + 1):
        t = k / LINE_RATE
        if k % round(LINE_RATE) == 0:
            mode = OFFBOARD if t < 10.0 else HOLD
            b.heartbeat(t, 1, mode, True)
            b.heartbeat(t, 2, mode, True)
            b.named_value(t, "min_sep", 4.5)
        x = LINE_SPEED * t
        b.position(t, 1, (x, 0.0, 10.0), (LINE_SPEED, 0.0, 0.0))
        b.position(t, 2, (x, WING_Y, 10.0), (LINE_SPEED, 0.0, 0.0))
        b.setpoint(t, 1, (LINE_SPEED, 0.0, 0.0))
        b.setpoint(t, 2, (LINE_SPEED, 0.0, 0.0))
        b.debug_vect(t, "apf1", (40.0 - x, 0.0, LINE_SPEED))
        b.debug_vect(t, "apf2", (0.5, 0.0, LINE_SPEED))
    return b


#: A mission for the re-planning tests: the leader passes 1.2 m from a cylinder.
REPLAN_MISSION: dict[str, Any] = {
    "version": 1,
    "name": "replan",
    "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": ORIGIN[2]},
    "ground": 0.0,
    "goal": [30.0, 0.0, 10.0],
    "vehicles": [
        {"id": "lead", "role": "leader", "start": [0, 0, 10], "system_id": 1},
        {
            "id": "wing",
            "role": "follower",
            "start": [-3, 0, 10],
            "slot": {"offset": [-3, 0, 0]},
            "system_id": 2,
        },
    ],
    "obstacles": [{"type": "cylinder", "center": [12.0, 2.2], "radius": 1.0, "height": 30.0}],
}


def planned_log(
    mission: Any, ticks: int, *, form_up: int = 5, race: bool = True, diagnostics: bool = True
) -> TlogBuilder:
    """A flight log whose mission-phase setpoints come from the planner itself.

    ``form_up`` ticks of made-up setpoints first (before the "mission: to the goal" event,
    which the re-planner must skip), then ``ticks`` mission ticks at ``rate_hz``: each
    vehicle reports its position 20 ms before the tick, the planner runs on the positions a
    reader decodes from those reports, the setpoints (the flight's
    :class:`~apf_mav.control.SetpointLaw`)
    and the goal distances (DEBUG_VECT ``apf<id>``) are recorded at the tick, and the
    vehicles then fly the setpoints exactly. With ``race``, a second report arrives 1 ms
    before the tick, after the planner read its positions. Without ``diagnostics`` no
    goal distances are recorded.
    """
    from apf_mav.control import SetpointLaw
    from apf_mav.planner import FleetState, Planner

    dt = 1.0 / mission.flight.rate_hz
    sids = [v.system_id for v in mission.vehicles]
    n = len(sids)
    X = np.array(mission.starts, dtype=float)
    V = np.zeros((n, 3))
    law = SetpointLaw.for_mission(mission)
    motion = law.start_motion(dt)
    b = TlogBuilder()
    b.statustext(0.0, "forming up on the starts")
    t = 0.0
    for k in range(form_up):
        t = k * dt
        for i, s in enumerate(sids):
            b.position(t - 0.02, s, X[i], V[i])
            b.setpoint(t, s, (0.0, 0.0, 0.3))  # nothing the planner would command
    previous = np.tile(np.array([0.0, 0.0, 0.3], dtype=np.float32).astype(float), (n, 1))
    for _ in range(form_up):  # the barrier's model saw the form-up setpoints too
        motion = motion.sent(previous)
    t_mission = t + dt
    b.statustext(t_mission - 0.5 * dt, "mission: to the goal")
    planner = Planner.from_mission(mission)
    state = planner.initial_state()
    for k in range(ticks):
        t = t_mission + k * dt
        for i, s in enumerate(sids):
            b.position(t - 0.02, s, X[i], V[i])
        seen = np.array([decoded(x) for x in X])
        cmds, state = planner.step(FleetState(seen), state)
        v = law.mission(cmds, seen, previous, dt, np.ones(n, dtype=bool), motion)
        if race:
            for i, s in enumerate(sids):
                b.position(t - 0.001, s, X[i] + 0.019 * V[i] + (0.05, 0.0, 0.0), V[i])
        for i, s in enumerate(sids):
            b.setpoint(t, s, v[i])
            if diagnostics:
                b.debug_vect(t, f"apf{s}", (cmds.goal_distance[i], cmds.escape[i], 0.0))
        v32 = v.astype(np.float32).astype(float)  # what the log holds
        previous = v32
        motion = motion.sent(v32)
        V = v32
        X = X + v32 * dt
    b.statustext(t + dt, "arrived: made up for the test")
    return b
