"""One planner per companion computer: each vehicle flies itself and shares its state with
its peers over MAVLink (the peer bus), on the same planner and flight phases as the
centralised flight.

- :mod:`~apf_mav.onboard.bus` — the peer bus: MAVLink 2 encoding, recognition, UDP;
- :mod:`~apf_mav.onboard.peer` — a peer as a :class:`~apf_mav.flight.link.VehicleLink`;
- :mod:`~apf_mav.onboard.flight` — the onboard flight and its coordination rules;
- :mod:`~apf_mav.onboard.fly` — ``fly_onboard()``: connect the own autopilot, fly.
"""

from apf_mav.onboard.bus import COMPANION_COMPONENT, OwnReport, PeerBus, PeerTable, Phase
from apf_mav.onboard.flight import OnboardFlight, onboard_flight
from apf_mav.onboard.fly import fly_onboard
from apf_mav.onboard.peer import PeerLink

__all__ = [
    "COMPANION_COMPONENT",
    "OnboardFlight",
    "OwnReport",
    "PeerBus",
    "PeerLink",
    "PeerTable",
    "Phase",
    "fly_onboard",
    "onboard_flight",
]
