"""Synthetic logs of a whole formation flown by ``apf-mav fly``: the shipped six-vehicle
formation (two stacked columns of followers) on a straight line, with the controller's own
event lines, for the replay's outcome, mission-agreement, table and plot tests.

The formation flies rigidly: the leader from its start towards the goal at ``SPEED``, each
follower exactly at leader + slot offset, so every formation error is zero and the stacked
followers' clearances to the (vertical) cylinders are identical.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from apf_mav.mission import Mission
from tests.logs.synth import CONTROLLER, HOLD, OFFBOARD, ORIGIN, TlogBuilder

#: MAV_LANDED_STATE: on the ground, in the air.
ON_GROUND, IN_AIR = 1, 2
RATE = 10.0  # Hz
SPEED = 2.0  # m/s

_SLOTS: list[tuple[str, int, tuple[float, float, float]]] = [
    ("f1", 2, (-3.0, 0.0, 1.5)),
    ("f2", 3, (-3.0, 0.0, -1.5)),
    ("f3", 4, (-6.0, 0.0, 3.0)),
    ("f4", 5, (-6.0, 0.0, 0.0)),
    ("f5", 6, (-6.0, 0.0, -3.0)),
]

#: The shipped formation's leader and five followers (f1 above f2; f3, f4, f5 in one
#: column), flying east 40 m past six obstacles that stand well clear of the line.
FLEET_MISSION: dict[str, Any] = {
    "version": 1,
    "name": "fleet",
    "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": ORIGIN[2]},
    "ground": 0.0,
    "goal": [40.0, 0.0, 10.0],
    "vehicles": [
        {"id": "leader", "role": "leader", "start": [0, 0, 10], "system_id": 1},
        *(
            {
                "id": name,
                "role": "follower",
                "start": [o[0], o[1], 10 + o[2]],
                "slot": {"offset": list(o)},
                "system_id": sid,
            }
            for name, sid, o in _SLOTS
        ),
    ],
    "obstacles": [
        {"type": "cylinder", "center": [5.0 + 7.0 * k, 12.0 if k % 2 else -12.0],
         "radius": 2.0, "height": 40.0}
        for k in range(5)
    ] + [{"type": "cone", "center": [45.0, 20.0], "radius": 6.0, "height": 30.0}],
    "flight": {"goal_tolerance": 0.5, "slot_tolerance": 1.0},
}  # fmt: skip


def fleet_mission(**top: Any) -> Mission:
    return Mission.from_dict({**FLEET_MISSION, **top})


def say(b: TlogBuilder, t: float, text: str, severity: int = 6, ident: int = 1) -> None:
    """A controller STATUSTEXT as the flight's TlogWriter sends it: in 50-byte chunks that
    share ``ident``, ``chunk_seq`` counting up."""
    data = text.encode()
    for seq, lo in enumerate(range(0, max(len(data), 1), 50)):
        msg = mavlink.MAVLink_statustext_message(severity, data[lo : lo + 50], ident, seq)
        b.add(t, msg, CONTROLLER, 190)


def fleet_log(
    stop_at: float | None = None,
    hold_for: float = 0.0,
    events: Sequence[tuple[float, str]] = (),
    *,
    climb: float = 0.0,
    land: float = 0.0,
) -> TlogBuilder:
    """The formation east from x = 0 at ``SPEED`` (the goal at x = 40 takes 20 s).

    With ``stop_at``, every vehicle stops dead there (far from the goal) and hovers for
    ``hold_for`` s more, as after an abort or a signal. ``climb`` s of take-off on the spot
    before the mission (the leader climbs; the followers wait on the ground, 20 m from their
    slots) and ``land`` s of return after it (the leader descends at 1 m/s, the followers
    also fly north at 3 m/s: formation errors grow) can be added. The controller says
    "mission: to the goal" as the mission begins and then the ``events`` (times from that
    moment, each given a chunk id of its own).
    """
    b = TlogBuilder()
    ids = [1] + [sid for _, sid, _ in _SLOTS]
    offsets = [np.zeros(3)] + [np.array(o) for _, _, o in _SLOTS]
    start = np.array([0.0, 0.0, 10.0])
    flight_end = stop_at if stop_at is not None else 40.0 / SPEED
    total = climb + flight_end + hold_for + land
    for k in range(round(total * RATE) + 1):
        t = k / RATE
        tm = t - climb  # mission time
        if tm < 0:  # take-off: the leader rises; the followers are still on the ground
            frac = t / climb
            where = [start * np.array([1, 1, frac])] + [
                np.array([o[0], o[1] + 20.0, 0.0]) for o in offsets[1:]
            ]
            air = [True] + [False] * (len(ids) - 1)
        else:
            x = SPEED * min(tm, flight_end)
            centre = start + np.array([x, 0.0, 0.0])
            where = [centre + o for o in offsets]
            air = [True] * len(ids)
            after = tm - flight_end - hold_for
            if after > 0:  # the return: down, and the followers north
                north = np.array([0.0, 3.0 * after, -after])
                where = [where[0] - (0.0, 0.0, after), *(p + north for p in where[1:])]
        moving = 0.0 <= tm < flight_end
        for sid, p, up in zip(ids, where, air, strict=True):
            b.position(t, sid, p, (SPEED if moving else 0.0, 0.0, 0.0))
            if k % round(RATE) == 0:
                b.heartbeat(t, sid, OFFBOARD if moving else HOLD, True)
                b.landed(t, sid, IN_AIR if up else ON_GROUND)
    say(b, climb, "mission: to the goal")
    for n, (t, text) in enumerate(events, start=2):
        say(b, climb + t, text, ident=n)
    return b
