"""The bad mission files of the loader tests, in one place: apf-mav's own loader tests
(tests/mission/test_mission.py) and the mock's (tests/sitl_mock/test_mission_errors.py) load
the same documents.

Each case is an edit of :data:`tests.support.mission.BASE` (``(old, new)`` replacements, see
:func:`~tests.support.mission.edit`) with the exact message apf-mav gives for it, the file's
path cut (``":24: obstacles[0].heigth: unknown key (did you mean 'height'?)"``).
"""

from __future__ import annotations

import pytest

from tests.support.mission import BASE, edit

__all__ = [
    "BOTH",
    "DOCUMENT_ERRORS",
    "EMPTY_TEXTS",
    "LEADER_SLOT",
    "NOT_A_MAPPING",
    "RULE_ERRORS",
    "SCHEMA_ERRORS",
    "TWO_LEADERS",
    "VEHICLES_NOT_A_LIST",
    "vehicles_as",
]

#: One defect each against the schema (types, bounds, unknown and missing keys).
SCHEMA_ERRORS = [
    pytest.param(
        [("planner:\n", "colour: red\nplanner:\n")],
        ":26: colour: unknown key",
        id="top-unknown",
    ),
    pytest.param(
        [("radius: 3.0, height: 30.0", "radius: 3.0, heigth: 30.0")],
        ":24: obstacles[0].heigth: unknown key (did you mean 'height'?)",
        id="nested-unknown-typo",
    ),
    pytest.param(
        [("    system_id: 2\n", "    system_id: 2\n    colour: red\n")],
        ":14: vehicles[1].colour: unknown key",
        id="vehicle-unknown",
    ),
    pytest.param(
        [("method: robust", "methd: robust")],
        ":27: planner.methd: unknown key (did you mean 'method'?)",
        id="planner-unknown",
    ),
    pytest.param(
        [("system_id: 2", "system_id: two")],
        ":13: vehicles[1].system_id: must be an integer (got 'two')",
        id="wrong-type-int",
    ),
    pytest.param(
        [("radius: 4.0", "radius: '4.0'")],
        ":25: obstacles[1].radius: must be a number (got '4.0')",
        id="wrong-type-quoted-number",
    ),
    pytest.param(
        [("radius: 4.0", "radius: yes")],
        ":25: obstacles[1].radius: must be a number (got true)",
        id="wrong-type-bool",
    ),
    pytest.param(
        [("name: test", "name: 7")], ":2: name: must be a string (got 7)", id="wrong-type-str"
    ),
    pytest.param(
        [("id: f2", "id: 2")],
        ":14: vehicles[2].id: must be a string (got 2)",
        id="id-not-a-string",
    ),
    pytest.param(
        [("id: f2", "id: 'f 2'")],
        ":14: vehicles[2].id: may contain only letters, digits and _ . - (got 'f 2')",
        id="id-bad-characters",
    ),
    pytest.param(
        [("planner:\n  method: robust", "planner: 3")],
        ":26: planner: must be a mapping (got 3)",
        id="section-not-a-mapping",
    ),
    pytest.param(
        [("radius: 4.0", "radius: -4.0")],
        ":25: obstacles[1].radius: must be > 0 (got -4.0)",
        id="negative-radius",
    ),
    pytest.param(
        [("height: 30.0", "height: 0")],
        ":24: obstacles[0].height: must be > 0 (got 0)",
        id="zero-height",
    ),
    pytest.param(
        [("type: cone", "type: box")],
        ":25: obstacles[1].type: must be 'cylinder' or 'cone' (got 'box')",
        id="obstacle-type",
    ),
    pytest.param(
        [("method: robust", "method: fancy")],
        ":27: planner.method: must be 'traditional', 'paper' or 'robust' (got 'fancy')",
        id="planner-method",
    ),
    pytest.param(
        [("method: robust", "method: robust\n  k_obs: -1")],
        ":28: planner.k_obs: must be >= 0 (got -1)",
        id="planner-bound",
    ),
    pytest.param(
        [("goal: [40, 40, 10]", "goal: [40, 40]")],
        ":5: goal: must be a list of 3 numbers (got [40, 40])",
        id="vector-length",
    ),
    pytest.param(
        [("goal: [40, 40, 10]", "goal: [40, x, 10]")],
        ":5: goal[1]: must be a number (got 'x')",
        id="vector-element",
    ),
    pytest.param(
        [("goal: [40, 40, 10]", "goal: [40, .nan, 10]")],
        ":5: goal[1]: must be a finite number (got nan)",
        id="not-finite",
    ),
    pytest.param(
        [("method: robust", "method: robust\n  step: .inf")],
        ":28: planner.step: must be a finite number (got inf)",
        id="not-finite-planner",
    ),
    pytest.param(
        [("center: [10, 30]", "center: [10, 30, 0]")],
        ":25: obstacles[1].center: must be a list of 2 numbers (got [10, 30, 0])",
        id="center-length",
    ),
    pytest.param([("name: test\n", "")], ":1: name: is required", id="missing-top-level-field"),
    pytest.param(
        [("    system_id: 3\n", "")],
        ":14: vehicles[2].system_id: is required",
        id="missing-nested-field",
    ),
    pytest.param(
        [("system_id: 3", "system_id: 300")],
        ":22: vehicles[2].system_id: must be <= 255 (got 300)",
        id="system-id-range",
    ),
    pytest.param(
        [("lat: 47.397742", "lat: 97.4")],
        ":3: origin.lat: must be <= 90 (got 97.4)",
        id="origin-range",
    ),
    pytest.param(
        [("on_arrival: land", "on_arrival: crash")],
        ":29: flight.on_arrival: must be 'hold', 'land' or 'return' (got 'crash')",
        id="flight-literal",
    ),
    pytest.param(
        [("system_id: 1}", "system_id: 1, connection: serial}")],
        ":7: vehicles[0].connection: must be 'mock' or a MAVSDK URL such as "
        "'udpin://127.0.0.1:14541' (got 'serial')",
        id="connection",
    ),
]


#: ``vehicles:`` given as something else than a non-empty list (see :func:`vehicles_as`).
VEHICLES_NOT_A_LIST = [
    ("5", ":6: vehicles: must be a list (got 5)"),
    ("[]", ":6: vehicles: needs at least 1 item"),
    ("{lead: 1}", ":6: vehicles: must be a list (got {lead: 1})"),
]


def vehicles_as(value: str) -> str:
    """BASE with its vehicle list replaced by ``value`` (YAML text)."""
    head, rest = BASE.split("vehicles:\n")
    return head + f"vehicles: {value}\n" + "obstacles:" + rest.split("obstacles:")[1]


BOTH = ("slot: {offset: [-3, 0, 0]}", "slot: {offset: [-3, 0, 0], distance: 3}")
LEADER_SLOT = ("system_id: 1}", "system_id: 1, slot: {offset: [1, 1, 1]}}")
TWO_LEADERS = (
    "    role: follower\n    start: [0, -3, 5]\n    home: [3, 3]\n    slot:\n"
    "      distance: 3.0\n      azimuth_deg: 90\n      elevation_deg: 0\n",
    "    role: leader\n    start: [0, -3, 5]\n    home: [3, 3]\n",
)

#: One defect each against the rules between fields (slots, ids, leaders, clearances...).
RULE_ERRORS = [
    pytest.param(
        [("distance: 3.0", "distance: -3.0")],
        ":19: vehicles[2].slot.distance: must be > 0 (got -3.0)",
        id="slot-negative-distance",
    ),
    pytest.param(
        [("elevation_deg: 0", "elevation_deg: 95")],
        ":21: vehicles[2].slot.elevation_deg: must be <= 90 (got 95)",
        id="slot-elevation-range",
    ),
    pytest.param(
        [BOTH],
        ":12: vehicles[1].slot: give either offset or distance/azimuth_deg/elevation_deg, not both",
        id="slot-both-forms",
    ),
    pytest.param(
        [("slot: {offset: [-3, 0, 0]}", "slot: {}")],
        ":12: vehicles[1].slot: give offset: [dx, dy, dz] or distance, azimuth_deg and "
        "elevation_deg",
        id="slot-neither-form",
    ),
    pytest.param(
        [("      elevation_deg: 0\n", "")],
        ":18: vehicles[2].slot.elevation_deg: is required with distance and azimuth_deg",
        id="slot-partial-angles",
    ),
    pytest.param(
        [("slot: {offset: [-3, 0, 0]}", "slot: {offset: [-3, 0]}")],
        ":12: vehicles[1].slot.offset: must be a list of 3 numbers (got [-3, 0])",
        id="slot-offset-length",
    ),
    pytest.param(
        [("id: f2", "id: f1")],
        ":14: vehicles[2].id: duplicate id 'f1' (also vehicles[1])",
        id="duplicate-id",
    ),
    pytest.param(
        [("system_id: 3", "system_id: 2")],
        ":22: vehicles[2].system_id: duplicate system id 2 (also vehicles[1])",
        id="duplicate-system-id",
    ),
    pytest.param(
        [("system_id: 3", "system_id: 245")],
        ":22: vehicles[2].system_id: 245 is flight.controller_system_id, the controller's own id",
        id="controller-id-clash",
    ),
    pytest.param(
        [
            ("system_id: 3", "system_id: 7"),
            ("on_arrival: land", "on_arrival: land\n  controller_system_id: 7"),
        ],
        ":22: vehicles[2].system_id: 7 is flight.controller_system_id, the controller's own id",
        id="controller-id-clash-custom",
    ),
    pytest.param(
        [
            (
                "role: leader, start: [0, 0, 5]",
                "role: follower, slot: {offset: [3, 3, 0]}, start: [0, 0, 5]",
            )
        ],
        ":6: vehicles: no leader: exactly one vehicle needs role: leader",
        id="zero-leaders",
    ),
    pytest.param(
        [TWO_LEADERS],
        ":15: vehicles[2].role: a second leader (vehicles[0] is one): exactly one is allowed",
        id="two-leaders",
    ),
    pytest.param(
        [("    slot: {offset: [-3, 0, 0]}\n", "")],
        ":8: vehicles[1].slot: a follower needs a slot",
        id="follower-without-slot",
    ),
    pytest.param(
        [LEADER_SLOT],
        ":7: vehicles[0].slot: the leader has no slot (it flies to goal)",
        id="leader-with-slot",
    ),
    pytest.param(
        [("start: [0, 0, 5]", "start: [20, 21, 5]")],
        ":7: vehicles[0].start: inside obstacles[0] (cylinder)",
        id="start-inside-cylinder",
    ),
    pytest.param(
        [("start: [0, 0, 5]", "start: [20, 23.1, 5]")],
        ":7: vehicles[0].start: 0.10 m from obstacles[0] (cylinder), closer than "
        "planner.vehicle_radius 0.2 m",
        id="start-grazing-cylinder",
    ),
    pytest.param(
        [("start: [-3, 0, 5]", "start: [10, 30, 19]")],
        ":10: vehicles[1].start: inside obstacles[1] (cone)",
        id="start-inside-cone",
    ),
    pytest.param(
        [("start: [-3, 0, 5]", "start: [10, 32.5, 5]")],
        ":10: vehicles[1].start: inside obstacles[1] (cone)",
        id="start-inside-cone-flank",
    ),
    pytest.param(
        [("start: [0, -3, 5]", "start: [10, 30, -20]")],
        ":16: vehicles[2].start: inside obstacles[1] (cone)",
        id="start-inside-cone-below-ground",
    ),
    pytest.param(
        [("goal: [40, 40, 10]", "goal: [20, 20, 30.1]")],
        ":5: goal: 0.10 m from obstacles[0] (cylinder), closer than planner.vehicle_radius 0.2 m",
        id="goal-on-cylinder-top",
    ),
    pytest.param(
        [("goal: [40, 40, 10]", "goal: [11, 30, 5]")],
        ":5: goal: inside obstacles[1] (cone)",
        id="goal-inside-cone",
    ),
    pytest.param(
        [("start: [0, -3, 5]", "start: [-3, 0.1, 5]")],
        ":16: vehicles[2].start: 0.10 m from f1's start, closer than "
        "2·planner.vehicle_radius 0.4 m",
        id="starts-overlap",
    ),
    pytest.param(
        [("azimuth_deg: 90", "azimuth_deg: 0")],
        ":18: vehicles[2].slot: 0.00 m from f1's slot, closer than 2·planner.vehicle_radius 0.4 m",
        id="slots-collapse",
    ),
    pytest.param(
        [("slot: {offset: [-3, 0, 0]}", "slot: {offset: [0, 0, 0.3]}")],
        ":12: vehicles[1].slot: 0.30 m from the leader 'lead', closer than "
        "2·planner.vehicle_radius 0.4 m",
        id="slot-on-leader",
    ),
    pytest.param(
        [("max: [60, 60, 40]", "max: [60, -30, 40]")],
        ":30: flight.geofence: min must be < max on every axis (y: -20 >= -30)",
        id="geofence-order",
    ),
    pytest.param(
        [("on_arrival: land", "on_arrival: land\n  cruise_speed: 8")],
        ":30: flight.cruise_speed: must be <= flight.max_speed 6 (got 8)",
        id="cruise-above-max",
    ),
    pytest.param(
        [("on_arrival: land", "on_arrival: land\n  min_separation: 0.4")],
        ":30: flight.min_separation: must be > 2·planner.vehicle_radius = 0.4 m, where "
        "drones collide (got 0.4)",
        id="min-separation-margin",
    ),
]

#: Whole documents that are not a mapping, with the kind apf-mav names:
#: ``:1: the top level must be a mapping (version: 1, name, goal, vehicles, ...), got KIND``.
NOT_A_MAPPING = [
    ("- 1\n- 2\n", "a list"),
    ("hello\n", "a string"),
    ("42\n", "int 42"),
    ("~\n", "nothing"),
]

#: Files with no document: ``empty file: expected a mission (version: 1, name, ...)``.
EMPTY_TEXTS = ["", "\n\n", "# only a comment\n"]

#: The document layer: YAML syntax and indentation, an unsafe tag, two documents, duplicate
#: keys (each ``(text, expected)``).
DOCUMENT_ERRORS = [
    pytest.param(
        edit(BASE, ("start: [-3, 0, 5]", "start: [-3, 0, 5")),
        ":11: invalid YAML: expected ',' or ']', but got ':' "
        "(while parsing a flow sequence started on line 10)",
        id="yaml-syntax",
    ),
    pytest.param(
        edit(
            BASE,
            (
                "    role: follower\n    start: [0, -3, 5]",
                "   role: follower\n    start: [0, -3, 5]",
            ),
        ),
        ":15: invalid YAML: expected <block end>, but found '<block mapping start>' "
        "(while parsing a block collection started on line 7)",
        id="yaml-indentation",
    ),
    pytest.param(
        edit(BASE, ("goal: [40, 40, 10]", "goal: !!python/tuple [40, 40, 10]")),
        ":5: invalid YAML: could not determine a constructor for the tag "
        "'tag:yaml.org,2002:python/tuple'",
        id="yaml-unsafe-tag",
    ),
    pytest.param(
        BASE + "---\nversion: 1\n",
        ":31: invalid YAML: expected a single document in the stream, but found another document",
        id="two-documents",
    ),
    pytest.param(
        edit(BASE, ("    home: [3, 3]\n", "    home: [3, 3]\n    home: [4, 4]\n")),
        ":18: vehicles[2]: duplicate key 'home' (first on line 17)",
        id="duplicate-key",
    ),
    pytest.param(
        edit(BASE, ("name: test\n", "name: test\nname: again\n")),
        ":3: duplicate key 'name' (first on line 2)",
        id="duplicate-top-level-key",
    ),
]
