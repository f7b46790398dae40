"""The setpoint law: one planner tick → velocity setpoints, pure and deterministic.

:class:`SetpointLaw` is built once from a mission and called every tick by the flight, and
by ``apf-mav replay --replan`` on the recorded positions: the same code, so a flight's
setpoints can be reproduced from its log. A tick's velocities come from
:func:`velocity_commands`: cruise speed with a slow-down near the target, followers
flying their leader's velocity and closing in on their slots (up to ``max_speed``), the
leader waiting for a follower far out of its slot, an acceleration limit, then the velocity
barrier (:mod:`apf_mav.control.barrier`), the altitude floor and the geofence
(:func:`enforce_limits`), and ``max_speed``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from apf_mav.control.barrier import DEFAULT_LAG, Lag, Motion, safety_barrier
from apf_mav.core import formation
from apf_mav.core.geometry import FloatArray, Obstacles, vector_length
from apf_mav.mission import FlightConfig, Mission
from apf_mav.planner import Commands

__all__ = [
    "ACCEL_LIMIT",
    "DECEL",
    "FINISH_GAIN",
    "LIMIT_LOOKAHEAD_S",
    "SetpointLaw",
    "enforce_limits",
    "velocity_commands",
    "yaw_degrees",
]

#: Acceleration limit of the setpoints (m/s²).
ACCEL_LIMIT = 3.0
#: Deceleration the slow-down profile plans with (m/s²): speed ≤ √(2·a·ρ).
DECEL = 1.5
#: Near its target a vehicle's speed is at most this gain × distance (1/s).
FINISH_GAIN = 1.0
#: A follower flies its leader's last setpoint (its slot moves with the leader) plus a
#: closing speed toward its slot of CATCH_GAIN × its error, at most √(2·DECEL·error): no
#: faster than it can brake from before the slot. Escaping, or under a leader another
#: companion commands, it flies its leader's speed along the planner's direction instead,
#: that share of it reaching 1 at CATCH_RADIUS_SHARE × ``slot_tolerance`` from its slot,
#: plus CATCH_GAIN × its error.
CATCH_GAIN = 1.0
CATCH_RADIUS_SHARE = 0.5
#: The leader waits for a follower far out of its slot: its speed falls linearly from 1 at
#: LEADER_WAIT_FROM × ``slot_tolerance`` to LEADER_WAIT_FLOOR, LEADER_WAIT_SPAN × (1 −
#: floor) slot tolerances further. Followers detour round obstacles (their paths are up to a
#: third longer, offline too) and fly up to max_speed to catch up, so the leader only slows.
LEADER_WAIT_FROM = 4.0
LEADER_WAIT_SPAN = 8.0
LEADER_WAIT_FLOOR = 0.8
#: Altitude floor and geofence: the velocity toward a limit is at most (distance / this) (s).
LIMIT_LOOKAHEAD_S = 1.0
#: An acceleration step shorter than this (m/s) is not scaled (no division by zero).
SPEED_EPS = 1e-12
#: Below this horizontal speed (m/s) ``along_track`` keeps the previous yaw.
YAW_MIN_SPEED = 0.3


def velocity_commands(
    commands: Commands,
    positions: FloatArray,
    previous: FloatArray,
    flight: FlightConfig,
    ground: float,
    dt: float,
    *,
    followers: np.ndarray | None,
    leader: int,
    formation_error: FloatArray | None = None,
    obstacles: Obstacles | None = None,
    vehicle_radius: float = 0.2,
    active: np.ndarray | None = None,
    motion: Motion | None = None,
    leader_velocity: FloatArray | None = None,
) -> FloatArray:
    """ENU velocity setpoints (n, 3) from one planner tick.

    Parameters
    ----------
    commands : the planner's output (directions, distances to the targets)
    positions : (n, 3) positions the tick planned on
    previous : (n, 3) the last setpoints (for the acceleration limit)
    followers : (n,) bool, followers flying their slots (``None``: every vehicle flies to an
        explicit target on its own, as in form-up and return)
    formation_error : (n,) followers' distance to their slots; the leader slows down while
        a follower is out of ``slot_tolerance``
    obstacles, vehicle_radius, active, motion : for :func:`safety_barrier` (``active``:
        the vehicles commanded, the others are only kept away from; ``motion``: the model
        of where their velocities are going, vehicles at rest with :data:`DEFAULT_LAG` if
        not given)
    leader_velocity : (3,) the leader's measured ENU velocity: what the followers fly on
        with where another process commands the leader (``motion`` says so), so that its
        setpoint is not known here; without it they fly their speed along the direction
    """
    rho = commands.goal_distance
    speed = np.minimum(flight.cruise_speed, np.sqrt(2.0 * DECEL * rho))
    speed = np.minimum(speed, FINISH_GAIN * rho)
    if followers is not None and followers.any():
        if formation_error is not None:
            worst = float(np.max(formation_error[followers], initial=0.0))
            tol = flight.slot_tolerance
            slow = 1.0 - (worst - LEADER_WAIT_FROM * tol) / (LEADER_WAIT_SPAN * tol)
            speed[leader] *= float(np.clip(slow, LEADER_WAIT_FLOOR, 1.0))
        closing = np.minimum(CATCH_GAIN * rho, np.sqrt(2.0 * DECEL * rho))
        lead = previous[leader]
        # The slots move with the leader: its last setpoint is fed forward whole where this
        # process sent it (its measured velocity where another did) and the follower is not
        # escaping (an escape's direction is its own: straight up, round the obstacle);
        # otherwise only its speed, along D, and less of it near the slot, where D turns
        # with every tick.
        whole = followers & (commands.escape == 0)
        if motion is not None and motion.response[leader] < 0:
            # another companion's leader: its setpoint is not known here, its velocity is
            if leader_velocity is None:
                whole[:] = False
            else:
                lead = np.asarray(leader_velocity, dtype=float)
        share = np.clip(rho / (CATCH_RADIUS_SHARE * flight.slot_tolerance), 0.0, 1.0)
        along = np.minimum(flight.max_speed, vector_length(lead) * share + CATCH_GAIN * rho)
        speed = np.where(whole, closing, np.where(followers, along, speed))
    v = commands.direction * speed[:, None]
    if followers is not None and followers.any():
        v[whole] += lead
    # acceleration limit
    dv = v - previous
    mag = np.linalg.norm(dv, axis=1)
    cap = ACCEL_LIMIT * dt
    scale = np.where(mag > cap, cap / np.maximum(mag, SPEED_EPS), 1.0)
    v = previous + dv * scale[:, None]
    if obstacles is not None:
        if motion is None:
            motion = Motion.start([DEFAULT_LAG] * len(v), dt)
        v = safety_barrier(
            v, positions, obstacles, vehicle_radius, flight.min_separation, motion, active
        )
    v = enforce_limits(v, positions, flight, ground)
    # no setpoint faster than max_speed
    mag = np.linalg.norm(v, axis=1)
    over = mag > flight.max_speed
    v[over] *= (flight.max_speed / mag[over])[:, None]
    return v


def enforce_limits(
    v: FloatArray, positions: FloatArray, flight: FlightConfig, ground: float
) -> FloatArray:
    """Clamp ENU velocities (n, 3) so that nobody heads below ``ground + min_altitude`` or out
    of the geofence: toward a limit at most (distance to it) / :data:`LIMIT_LOOKAHEAD_S`,
    and straight back where it is already beyond it."""
    v = v.copy()
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    if flight.geofence is not None:
        lo[:] = flight.geofence.min
        hi[:] = flight.geofence.max
    lo[2] = max(lo[2], ground + flight.min_altitude)
    room_lo = (lo - positions) / LIMIT_LOOKAHEAD_S  # ≤ 0 inside: the most negative velocity
    room_hi = (hi - positions) / LIMIT_LOOKAHEAD_S  # ≥ 0 inside
    v = np.maximum(v, room_lo)
    out: FloatArray = np.minimum(v, np.maximum(room_hi, room_lo))
    return out


def yaw_degrees(v_enu: Sequence[float], previous: float, flight: FlightConfig) -> float:
    """MAVLink yaw (degrees clockwise from north) for one setpoint: ``fixed`` keeps north;
    ``along_track`` faces the horizontal velocity (``yaw_ned = π/2 − ψ_enu``)."""
    if flight.yaw == "fixed":
        return 0.0
    if math.hypot(v_enu[0], v_enu[1]) < YAW_MIN_SPEED:
        return previous
    return math.degrees(math.pi / 2 - math.atan2(v_enu[1], v_enu[0])) % 360.0


@dataclass(frozen=True)
class SetpointLaw:
    """The setpoint law of one mission: what :func:`velocity_commands` needs besides a tick.

    Build it with :meth:`for_mission`; call :meth:`mission` for a mission-phase tick (the
    formation: leader to the goal, followers to their slots) and :meth:`explicit` for a tick
    to explicit targets (form-up, return legs). The barrier's :class:`Motion` is explicit
    state, like the planner's: :meth:`start_motion` once, then ``motion.sent(setpoints)``
    after every tick with what was sent.
    """

    flight: FlightConfig
    ground: float
    obstacles: Obstacles
    vehicle_radius: float
    leader: int
    is_follower: np.ndarray
    offsets: FloatArray
    lags: tuple[Lag, ...]

    @classmethod
    def for_mission(cls, mission: Mission, lags: Sequence[Lag] | None = None) -> SetpointLaw:
        """The law of ``mission``, each vehicle following setpoints as its ``lags`` say
        (:data:`DEFAULT_LAG` for every vehicle if not given)."""
        n = len(mission.vehicles)
        lags = tuple(lags) if lags is not None else (DEFAULT_LAG,) * n
        if len(lags) != n:
            raise ValueError(f"{len(lags)} lags for {n} vehicles")
        return cls(
            flight=mission.flight,
            ground=float(mission.ground or 0.0),
            obstacles=Obstacles.from_specs(mission.obstacles),
            vehicle_radius=mission.planner.vehicle_radius,
            leader=mission.leader_index,
            is_follower=np.array([not v.is_leader for v in mission.vehicles]),
            offsets=mission.slot_offsets,
            lags=lags,
        )

    def start_motion(self, period: float, sent_here: Sequence[bool] | None = None) -> Motion:
        """The barrier's model with every vehicle at rest, one setpoint every ``period`` s;
        ``sent_here``: the vehicles whose setpoints this process sends (all if not given)."""
        return Motion.start(self.lags, period, sent_here)

    def formation_errors(self, positions: FloatArray) -> FloatArray:
        """(n,) each follower's distance to its slot (the leader's: 0)."""
        return formation.formation_errors(positions, self.offsets, self.leader)

    def mission(
        self,
        commands: Commands,
        positions: FloatArray,
        previous: FloatArray,
        dt: float,
        active: np.ndarray,
        motion: Motion,
        leader_velocity: FloatArray | None = None,
    ) -> FloatArray:
        """ENU setpoints (n, 3) of a mission-phase tick; ``active``: the vehicles commanded;
        ``leader_velocity``: the leader's measured ENU velocity (see
        :func:`velocity_commands`)."""
        return self._tick(
            commands, positions, previous, dt, active, motion, formation=True,
            leader_velocity=leader_velocity,
        )  # fmt: skip

    def explicit(
        self,
        commands: Commands,
        positions: FloatArray,
        previous: FloatArray,
        dt: float,
        active: np.ndarray,
        motion: Motion,
    ) -> FloatArray:
        """ENU setpoints (n, 3) of a tick to explicit targets (form-up, return legs)."""
        return self._tick(commands, positions, previous, dt, active, motion, formation=False)

    def _tick(
        self,
        commands: Commands,
        positions: FloatArray,
        previous: FloatArray,
        dt: float,
        active: np.ndarray,
        motion: Motion,
        *,
        formation: bool,
        leader_velocity: FloatArray | None = None,
    ) -> FloatArray:
        return velocity_commands(
            commands,
            positions,
            previous,
            self.flight,
            self.ground,
            dt,
            followers=self.is_follower & active if formation else None,
            leader=self.leader,
            formation_error=self.formation_errors(positions) if formation else None,
            obstacles=self.obstacles,
            vehicle_radius=self.vehicle_radius,
            active=active,
            motion=motion,
            leader_velocity=leader_velocity,
        )
