"""A peer as the flight sees it: a :class:`~apf_mav.flight.link.VehicleLink` whose state is
what the peer bus heard, and whose commands wait for the peer's own announcement.

The onboard flight is the centralised :class:`~apf_mav.flight.sequence.Flight` with one
real link (this companion's autopilot) and one :class:`PeerLink` per other vehicle. A peer
flies itself, so its link sends nothing: ``arm()``, ``takeoff()`` and ``start_offboard()``
return once the peer says it has done so (the flight's own "every vehicle at once" steps
become the fleet's barriers), ``hold()``, ``land()``, setpoints and the emergency calls do
nothing. Its ``mode`` is its phase (:data:`~apf_mav.onboard.bus.PHASE_MODES`), so the
flight's failsafes see a peer that aborts as one that left the commanded mode, and a
silent one as lost.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import TracebackType

from apf_mav.control.barrier import Lag
from apf_mav.errors import FlightError, FlightTimeoutError, NotReadyError
from apf_mav.flight.link import VehicleState, poll_until
from apf_mav.mavlink.autopilot import Autopilot, Param
from apf_mav.mission import FlightConfig
from apf_mav.onboard.bus import PHASE_MODES, PeerTable, Phase

__all__ = ["PeerAutopilot", "PeerLink"]

#: Seconds a barrier (arming, take-off, offboard) waits for a peer by default.
BARRIER_S = 90.0


class PeerAutopilot(Autopilot):
    """What the flight's rules need of a peer's "autopilot": its phases as modes. Its
    response (``lag``) is this vehicle's own autopilot's: the planner plans every vehicle's
    row, but flies only its own."""

    name = "peer"
    commanded_mode = PHASE_MODES[Phase.MISSION]
    hold_mode = "HOLD"
    takeoff_mode = "TAKEOFF"

    def __init__(self, lag: Lag) -> None:
        self.lag = lag

    def mode_name(self, custom_mode: int) -> str:
        try:
            return PHASE_MODES[Phase(custom_mode)]
        except ValueError:
            return f"PHASE({custom_mode})"

    def failsafe_params(
        self,
        flight: FlightConfig,
        home_xy: tuple[float, float],
        ground: float,
        controller_system_id: int,
    ) -> list[Param]:
        return []  # its own companion sets them


class PeerLink:
    """Peer ``name`` (system id ``system_id``) as heard in ``table``."""

    def __init__(
        self,
        name: str,
        system_id: int,
        table: PeerTable,
        lag: Lag,
        *,
        link_timeout_s: float,
        barrier_s: float = BARRIER_S,
    ) -> None:
        self.name = name
        self.system_id = system_id
        self.table = table
        self.state: VehicleState = table.states[system_id]
        self.autopilot: Autopilot = PeerAutopilot(lag)
        self.setpoints_sent = 0
        self.telemetry_s = 0.0  # peers come over the bus, not through MAVSDK callbacks
        self.flies_itself = True
        self.barrier_s = barrier_s
        self.link_timeout_s = link_timeout_s

    @property
    def phase(self) -> Phase:
        return self.table.phases[self.system_id]

    async def _until(self, phase: Phase, what: str, within: float) -> None:
        """Wait until the peer announces ``phase`` or later; a peer that aborts instead
        fails the wait at once, naming its reason, and so does one silent for
        ``link_timeout_s`` (lost: its companion died, or the radio)."""

        def done() -> bool:
            return self.phase >= phase or self._silent()

        if not await poll_until(done, within):
            raise FlightTimeoutError(
                what, within, vehicle=self.name, detail=f"the peer says {self.phase.name}"
            )
        if self._silent() and self.phase < phase:
            age = self.state.link_age()
            problem = f"peer lost during {what} (silent for {age:.1f} s)"
            raise FlightError(problem, vehicle=self.name)
        if self.phase is Phase.ABORTING:
            said = self.state.statustexts[-1] if self.state.statustexts else "no reason heard"
            raise FlightError(f"the peer aborts ({said})", vehicle=self.name)

    def _silent(self) -> bool:
        return self.table.heard[self.system_id] and self.state.link_age() > self.link_timeout_s

    async def wait_ready(self, within: float) -> None:
        def done() -> bool:
            return self.phase >= Phase.READY and self.state.sample is not None

        if not await poll_until(done, within):
            missing = ["peer heard" if not self.table.heard[self.system_id] else "ready report"]
            if self.state.sample is None:
                missing.append("position")
            raise NotReadyError(self.name, within, missing, autopilot="peer")

    async def set_params(self, params: Sequence[Param]) -> None:
        return None

    async def request_rates(self, position_hz: float) -> None:
        return None

    async def arm(self) -> None:
        await self._until(Phase.ARMED, "peer arming", self.barrier_s)

    async def takeoff(self, altitude: float) -> None:
        await self._until(Phase.AIRBORNE, "peer take-off", self.barrier_s)

    async def start_offboard(self) -> None:
        await self._until(Phase.OFFBOARD, "peer offboard", self.barrier_s)

    def send_velocity(self, ned: tuple[float, float, float], yaw_deg: float) -> None:
        return None  # it flies itself

    async def hold(self) -> None:
        return None

    async def land(self) -> None:
        return None

    async def disarm(self) -> None:
        return None

    def emergency_zero(self) -> None:
        return None

    def emergency_hold(self) -> None:
        return None

    async def __aenter__(self) -> PeerLink:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        return None
