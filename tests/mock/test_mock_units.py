"""Geodesy, referee geometry, frame splitting and the mission reader."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.geo import EnuFrame
from sitl_mock.link import split_frames
from sitl_mock.mission import MissionError, default_layout, load_mission
from sitl_mock.referee import Obstacle, Referee, clearance, clearances

ORIGIN = (47.397742, 8.545594, 488.0)


def test_enu_frame_matches_pymap3d() -> None:
    f = EnuFrame(*ORIGIN)
    rng = np.random.default_rng(1234)
    for e, n, u in rng.uniform(-500, 500, size=(50, 3)):
        lat, lon, alt = f.to_geodetic(e, n, u)
        ref = pymap3d.enu2geodetic(e, n, u, *ORIGIN)
        assert lat == pytest.approx(float(ref[0]), abs=1e-9)
        assert lon == pytest.approx(float(ref[1]), abs=1e-9)
        assert alt == pytest.approx(float(ref[2]), abs=1e-4)
        back = f.from_geodetic(lat, lon, alt)
        assert back == pytest.approx((e, n, u), abs=1e-6)


CYL = Obstacle("cylinder", (10.0, 5.0), 3.0, 20.0)
CONE = Obstacle("cone", (0.0, 0.0), 4.0, 8.0)


def test_cylinder_clearance_cases() -> None:
    assert clearance(CYL, (15.0, 5.0, 3.0)) == pytest.approx(2.0)  # beside
    assert clearance(CYL, (10.0, 5.0, 3.0)) == 0.0  # inside
    assert clearance(CYL, (11.0, 5.0, 25.0)) == pytest.approx(5.0)  # above the top
    assert clearance(CYL, (16.0, 5.0, 24.0)) == pytest.approx(5.0)  # off the rim: 3-4-5


def test_cone_clearance_cases() -> None:
    assert clearance(CONE, (0.0, 0.0, 9.0)) == pytest.approx(1.0)  # above the apex
    assert clearance(CONE, (1.0, 0.0, 2.0)) == 0.0  # inside: radius at z=2 is 3
    # beside the slant: distance to the line through (4, 0) and (0, 8)
    h, z = 4.0, 4.0
    assert clearance(CONE, (h, 0.0, z)) == pytest.approx(
        abs(h * 8 + (z - 8) * 4) / math.hypot(4, 8)
    )


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-5, 30)),
        min_size=1,
        max_size=20,
    )
)
def test_vectorised_clearance_matches_scalar(points: list[tuple[float, float, float]]) -> None:
    obs = [CYL, CONE]
    got = clearances(obs, np.array(points))
    want = [[clearance(o, p) for o in obs] for p in points]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_referee_reports_each_contact_once() -> None:
    ref = Referee([CYL], vehicle_radius=0.2)
    far = np.array([[0.0, -20.0, 5.0], [5.0, -20.0, 5.0]])
    assert ref.check(0.0, [1, 2], far) == []
    touching = np.array([[13.1, 5.0, 5.0], [5.0, -20.0, 5.0]])
    new = ref.check(1.0, [1, 2], touching)
    assert [(c.system_id, c.other) for c in new] == [(1, "obstacle 0 (cylinder)")]
    assert ref.check(1.1, [1, 2], touching) == [], "a lasting contact is one contact"
    pair = np.array([[0.0, -20.0, 5.0], [0.3, -20.0, 5.0]])
    new = ref.check(2.0, [1, 2], pair)
    assert sorted((c.system_id, c.other) for c in new) == [(1, "vehicle 2"), (2, "vehicle 1")]
    assert len(ref.contacts) == 3


def test_split_frames_handles_junk_and_truncation() -> None:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav)
    frames, junk = split_frames(b"\x00\x01" + hb + hb[:5])
    assert frames == [hb] and junk == 2
    assert split_frames(b"") == ([], 0)
    assert split_frames(b"\xfd") == ([], 1)


def test_mission_reader(tmp_path: Path) -> None:
    p = tmp_path / "m.yaml"
    p.write_text(
        """
version: 1
origin: {lat: 47.0, lon: 8.0, alt: 400.0}
vehicles:
  - {id: a, role: leader, start: [0, 0, 6], system_id: 3}
  - {id: b, role: follower, start: [-3, 0, 7], home: [-3, 4], system_id: 5}
obstacles:
  - {type: cone, center: [10, 10], radius: 2.0, height: 9.0}
planner: {vehicle_radius: 0.3}
"""
    )
    m = load_mission(p)
    assert m.origin == (47.0, 8.0, 400.0)
    assert [(v.system_id, v.home_enu) for v in m.vehicles] == [
        (3, (0.0, 0.0, 0.0)),
        (5, (-3.0, 4.0, 0.0)),
    ]
    assert m.obstacles == (Obstacle("cone", (10.0, 10.0), 2.0, 9.0),)
    assert m.vehicle_radius == 0.3
    p.write_text("vehicles:\n  - {start: [0, 0], system_id: 1}\n")
    with pytest.raises(MissionError, match=r"vehicles\[0\]\.start"):
        load_mission(p)


def test_default_layout_distinct_homes() -> None:
    m = default_layout(4)
    assert [v.system_id for v in m.vehicles] == [1, 2, 3, 4]
    assert len({v.home_enu for v in m.vehicles}) == 4
