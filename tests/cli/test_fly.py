"""``apf-mav fly``'s own pieces that need no vehicle."""

from __future__ import annotations

from apf_mav.cli.fly import referee_contacts


def testreferee_contacts_make_a_one_line_problem() -> None:
    clean = {"collisions": 0, "errors": [], "vehicles": [{"system_id": 1, "contacts": []}]}
    assert referee_contacts(clean) == ""
    assert referee_contacts(None) == ""
    hit = {
        "collisions": 1,
        "errors": [],
        "vehicles": [
            {
                "system_id": 4,
                "contacts": [
                    {
                        "time": 27.5,
                        "system_id": 4,
                        "other": "obstacle 0 (cylinder)",
                        "distance": 0.1974,
                        "position": [12.0, 12.6, 22.3],
                    }
                ],
            }
        ],
    }
    line = referee_contacts(hit)
    assert line == ("1 problem(s): system 4 touched obstacle 0 (cylinder) (0.197 m) at t = 27.5 s")
    assert "\n" not in line
