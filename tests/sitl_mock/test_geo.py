"""Geodesy (:mod:`sitl_mock.geo`) against pymap3d, and the positions a vehicle reports against
the referee's truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d
import pytest

from sitl_mock.geo import EnuFrame
from sitl_mock.pytest_plugin import FleetFactory
from sitl_mock.vehicle import VehicleConfig
from tests.sitl_mock.mock_helpers import TWO_AND_OBSTACLES, Client, raw_takeoff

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


@pytest.mark.timeout(30)
def test_global_position_maps_to_the_mission_frame(
    tmp_path: Path, mock_fleet: FleetFactory, raw_client: Client
) -> None:
    """What a controller computes from GLOBAL_POSITION_INT (pymap3d, mission origin) is the
    referee's truth, for every vehicle with its own home and its own local frame; local NED
    plus HOME_POSITION (home's geodetic and local position) gives it too."""
    path = tmp_path / "m.yaml"
    path.write_text(TWO_AND_OBSTACLES)
    fleet = mock_fleet(mission=path, config=VehicleConfig.fast())
    c1, c2 = raw_client(fleet.base_port), raw_client(fleet.base_port + 1)
    raw_takeoff(c1, fleet)
    c2.connect()
    c1.poll(1.0)  # settle at the takeoff altitude: compare a still vehicle
    origin = (47.397742, 8.545594, 488.0)
    for sid, c in ((1, c1), (2, c2)):
        gpi = c.wait_for("GLOBAL_POSITION_INT", timeout=2.0)
        lpn = c.wait_for("LOCAL_POSITION_NED", timeout=2.0)
        mark = len(c.received)
        assert c.command(sid, 512, 242) == 0  # REQUEST_MESSAGE HOME_POSITION
        hp = c.wait_for("HOME_POSITION", timeout=1.0, since=mark)
        truth = fleet.state(sid)
        e, n, u = pymap3d.geodetic2enu(gpi.lat * 1e-7, gpi.lon * 1e-7, gpi.alt * 1e-3, *origin)
        # 1e-7° of latitude is 1.1 cm; altitude is in mm
        assert (float(e), float(n), float(u)) == pytest.approx(truth.world_enu, abs=0.03)
        he, hn, hu = pymap3d.geodetic2enu(
            hp.latitude * 1e-7, hp.longitude * 1e-7, hp.altitude * 1e-3, *origin
        )
        local = (float(he) - hp.y + lpn.y, float(hn) - hp.x + lpn.x, float(hu) + hp.z - lpn.z)
        assert local == pytest.approx(truth.world_enu, abs=0.03), (
            "local NED is relative to the vehicle's own origin, home known in it"
        )
        below = 0.0 if truth.armed else 0.45
        assert float(hu) == pytest.approx(-below, abs=0.01), "PX4's home: below until armed"
    assert fleet.state(2).world_enu == pytest.approx((-4.0, 0.0, 0.0))
