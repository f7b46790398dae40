"""Missions: the YAML file of docs/design.md §3, loaded into frozen, validated objects, and
the rules a mission must meet before it can fly.

``Mission.from_yaml(path)`` and ``Mission.from_dict(d)`` are the only ways in; both raise
:class:`~apf_mav.errors.MissionError`, whose ``str()`` is one line naming the file, the line
(where YAML gives one), the field path and the problem.

- :mod:`~apf_mav.mission.schema` — the models and the rules between fields;
- :mod:`~apf_mav.mission.loader` — YAML → model, every failure one line;
- :mod:`~apf_mav.mission.overrides` — fields replaced by dotted path (``--set``);
- :mod:`~apf_mav.mission.checks` — :func:`check_flyable`, what flying needs beyond loading
  (:func:`check_plannable`, the part an offline plan needs too).
"""

from apf_mav.mission._validation import SUPPORTED_VERSION
from apf_mav.mission.checks import check_flyable, check_plannable
from apf_mav.mission.overrides import parse_override
from apf_mav.mission.schema import (
    FlightConfig,
    Geofence,
    Mission,
    Obstacle,
    Origin,
    Policy,
    Slot,
    Vehicle,
    obstacle_clearance,
)

__all__ = [
    "SUPPORTED_VERSION",
    "FlightConfig",
    "Geofence",
    "Mission",
    "Obstacle",
    "Origin",
    "Policy",
    "Slot",
    "Vehicle",
    "check_flyable",
    "check_plannable",
    "obstacle_clearance",
    "parse_override",
]
