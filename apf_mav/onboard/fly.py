"""``fly_onboard()``: one vehicle's companion computer connects its own autopilot and flies
its part of the mission, sharing state with its peers over the peer bus."""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

from apf_mav.errors import UsageError
from apf_mav.flight.fly import fly
from apf_mav.flight.result import FlightResult
from apf_mav.mission import Mission
from apf_mav.onboard.flight import onboard_flight

__all__ = ["fly_onboard", "vehicle_index"]


def vehicle_index(mission: Mission, key: str) -> int:
    """The mission index of the vehicle named by ``key``: its id or its system id."""
    for k, v in enumerate(mission.vehicles):
        if key in (v.id, str(v.system_id)):
            return k
    names = ", ".join(v.id for v in mission.vehicles)
    raise UsageError(f"--vehicle {key!r}: no such vehicle in {mission.name} (ids: {names})")


async def fly_onboard(
    mission: Mission,
    own: int,
    url: str,
    *,
    listen: str,
    peers: Sequence[str],
    **options: Any,
) -> FlightResult:
    """Fly vehicle ``own`` (mission index) over MAVSDK to ``url``, its peers heard on
    ``listen`` and told on ``peers``; ``options`` are :func:`~apf_mav.flight.fly`'s."""
    maker = partial(onboard_flight, own=own, listen=listen, peers=peers)
    return await fly(
        mission, [url], vehicles=[own], make_flight=maker, log_tag=mission.vehicles[own].id,
        **options,
    )  # fmt: skip
