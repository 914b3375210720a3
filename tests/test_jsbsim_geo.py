"""Local tangent plane <-> latitude/longitude (WGS-84 radii of curvature)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uavcosim.plants.geo import LocalTangentPlane, radii_of_curvature


@given(st.floats(-60.0, 60.0), st.floats(-179.0, 179.0), st.floats(-5e3, 5e3), st.floats(-5e3, 5e3))
def test_round_trip_is_identity(lat0, lon0, x, y):
    g = LocalTangentPlane(lat0, lon0)
    lat, lon = g.to_geodetic(x, y)
    x2, y2 = g.to_local(lat, lon)
    assert x2 == pytest.approx(x, abs=1e-6) and y2 == pytest.approx(y, abs=1e-6)


@pytest.mark.parametrize("lat", [0.0, 30.0, 37.4, 45.0, 60.0, 80.0])
def test_metres_per_degree_match_the_standard_series(lat):
    """The WGS-84 series for the length of a degree (e.g. NGA; Wikipedia "Length of a degree"):
    lat: 111132.954 - 559.822 cos 2phi + 1.175 cos 4phi - 0.0023 cos 6phi,
    lon: 111412.84 cos phi - 93.5 cos 3phi + 0.118 cos 5phi   (metres)."""
    ph = math.radians(lat)
    ref_lat = 111132.954 - 559.822 * math.cos(2 * ph) + 1.175 * math.cos(4 * ph) - 0.0023 * math.cos(6 * ph)
    ref_lon = 111412.84 * math.cos(ph) - 93.5 * math.cos(3 * ph) + 0.118 * math.cos(5 * ph)
    a, b = LocalTangentPlane(lat, 0.0).metres_per_deg
    assert a == pytest.approx(ref_lat, abs=0.05)
    assert b == pytest.approx(ref_lon, abs=0.05)
    if lat == 45.0:  # and the tabulated values at 45 deg: 111.132 km and 78.847 km
        assert a == pytest.approx(111132.0, abs=1.0) and b == pytest.approx(78847.0, abs=1.0)


def test_north_is_latitude_and_east_is_longitude():
    g = LocalTangentPlane(37.4, -122.1)
    lat, lon = g.to_geodetic(1000.0, 0.0)
    assert lat > math.radians(37.4) and lon == pytest.approx(math.radians(-122.1))
    lat, lon = g.to_geodetic(0.0, 1000.0)
    assert lon > math.radians(-122.1) and lat == pytest.approx(math.radians(37.4))


def test_radii_at_pole_and_equator():
    m0, n0 = radii_of_curvature(0.0)
    assert n0 == 6378137.0 and m0 == pytest.approx(6335439.327, abs=1e-3)
    m90, n90 = radii_of_curvature(math.pi / 2)
    assert m90 == pytest.approx(n90) == pytest.approx(6399593.626, abs=1e-3)


def test_jsbsim_agrees_over_a_kilometre():
    """Fly 1 km north in JSBSim (its own WGS-84 geodesy): our inverse map gives ~1 km north."""
    from uavcosim.plants.base import InitialCondition
    from uavcosim.plants.jsbsim import JSBSimPlant

    with JSBSimPlant("aerosonde") as p:
        p.reset(InitialCondition(0.0, 0.0, 0.0, 30.0, 300.0))
        s = p.step(p.trim_command, 10.0)
    # 10 s at 30 m/s: about 300 m of ground track (trimmed, no wind)
    assert s.x_m == pytest.approx(300.0, rel=2e-3)
    assert abs(s.y_m) < 0.5


def test_bad_origin():
    with pytest.raises(ValueError, match="latitude"):
        LocalTangentPlane(95.0, 0.0)
