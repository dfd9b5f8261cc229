"""Latitude/longitude <-> local NED about a datum (flat earth with WGS-84 radii of curvature).

Accurate to centimetres over the few kilometres of an operating area.
"""

from __future__ import annotations

import math

A_WGS84 = 6378137.0
E2_WGS84 = 6.69437999014e-3


def _radii(lat_deg: float) -> tuple[float, float]:
    s = math.sin(math.radians(lat_deg))
    den = math.sqrt(1.0 - E2_WGS84 * s * s)
    r_n = A_WGS84 * (1.0 - E2_WGS84) / den**3  # meridian
    r_e = A_WGS84 / den  # prime vertical
    return r_n, r_e


def to_ned(lat_deg: float, lon_deg: float, datum_lat_deg: float, datum_lon_deg: float) -> tuple[float, float]:
    r_n, r_e = _radii(datum_lat_deg)
    north = math.radians(lat_deg - datum_lat_deg) * r_n
    east = math.radians(lon_deg - datum_lon_deg) * r_e * math.cos(math.radians(datum_lat_deg))
    return north, east


def to_latlon(north_m: float, east_m: float, datum_lat_deg: float, datum_lon_deg: float) -> tuple[float, float]:
    r_n, r_e = _radii(datum_lat_deg)
    lat = datum_lat_deg + math.degrees(north_m / r_n)
    lon = datum_lon_deg + math.degrees(east_m / (r_e * math.cos(math.radians(datum_lat_deg))))
    return lat, lon
