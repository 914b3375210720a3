"""Local tangent plane (x north, y east, metres) <-> geodetic latitude/longitude (WGS-84).

The JSBSim plant places the vehicle by latitude/longitude; the project works in a local frame
(``docs/architecture.md``). Near the origin (lat0, lon0) a metre north is 1/M degrees... exactly: the
meridian radius of curvature M and the prime-vertical radius N of the WGS-84 ellipsoid at lat0
give  dlat = x / (M + h0),  dlon = y / ((N + h0) cos lat0)  (the first-order tangent-plane map;
over the few kilometres of a scenario the neglected terms are below a centimetre per km^2/R, ~0.1 m
at 2.5 km). The map is linear, hence its inverse is exact and the round trip is the identity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS-84 first eccentricity squared."""


def radii_of_curvature(lat_rad: float) -> tuple[float, float]:
    """(M, N): meridian and prime-vertical radii of curvature of WGS-84 at ``lat_rad``, metres."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - WGS84_E2 * s2)
    n = WGS84_A_M / w
    m = WGS84_A_M * (1.0 - WGS84_E2) / w**3
    return m, n


@dataclass(frozen=True, slots=True)
class LocalTangentPlane:
    """x north / y east (m) about an origin (degrees, and height h0_m above the ellipsoid)."""

    lat0_deg: float
    lon0_deg: float
    h0_m: float = 0.0
    _k: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-89.0 <= self.lat0_deg <= 89.0):
            raise ValueError(f"origin latitude {self.lat0_deg} deg: must be within +-89 deg")
        if not (-180.0 <= self.lon0_deg <= 180.0):
            raise ValueError(f"origin longitude {self.lon0_deg} deg: must be within +-180 deg")
        k_lat, k_lon = self.metres_per_rad
        # cached for the per-tick conversions: (lat0, lon0 in rad, m per rad lat, m per rad lon)
        object.__setattr__(self, "_k", (math.radians(self.lat0_deg), math.radians(self.lon0_deg), k_lat, k_lon))

    @property
    def metres_per_rad(self) -> tuple[float, float]:
        """(metres per radian of latitude, metres per radian of longitude) at the origin."""
        lat0 = math.radians(self.lat0_deg)
        m, n = radii_of_curvature(lat0)
        return m + self.h0_m, (n + self.h0_m) * math.cos(lat0)

    @property
    def metres_per_deg(self) -> tuple[float, float]:
        """(metres per degree of latitude, metres per degree of longitude) at the origin."""
        a, b = self.metres_per_rad
        return a * math.pi / 180.0, b * math.pi / 180.0

    def to_geodetic(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Local (x north, y east) in m -> (latitude, longitude) in radians."""
        lat0, lon0, k_lat, k_lon = self._k
        return lat0 + x_m / k_lat, lon0 + y_m / k_lon

    def to_local(self, lat_rad: float, lon_rad: float) -> tuple[float, float]:
        """(latitude, longitude) in radians -> local (x north, y east) in m."""
        lat0, lon0, k_lat, k_lon = self._k
        dlon = (lon_rad - lon0 + math.pi) % (2.0 * math.pi) - math.pi
        return (lat_rad - lat0) * k_lat, dlon * k_lon
