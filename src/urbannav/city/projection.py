"""The city's local frame from geodetic coordinates: one projector for every user.

Loaded data (``city/load.py``), street networks (``city/streets.py``) and route points given
in latitude/longitude (``city/routing.py``) all place a WGS-84 point in the local frame by the
same transverse Mercator projection centred on the data's origin (``+proj=tmerc``, scale 1 on
the central meridian, false easting/northing 0), so that buildings, streets and routes cannot
disagree about where a point is. Easting ``x_E`` and northing ``x_N`` in metres; within the few
kilometres of a city the projection's scale error is below 1e-7 (``k = 1 + x_E^2 / (2 R^2)``).
"""

from __future__ import annotations


def local_transformer(lon0_deg: float, lat0_deg: float):
    """A ``pyproj.Transformer`` from (lon, lat) in degrees (``always_xy``) to (x_E, x_N) in
    metres of the local frame centred on ``(lon0_deg, lat0_deg)``."""
    from pyproj import Transformer  # pyproj's database loads in ~0.3 s: only for loaded cities

    local = (
        f"+proj=tmerc +lat_0={lat0_deg} +lon_0={lon0_deg} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
    )
    return Transformer.from_crs("EPSG:4326", local, always_xy=True)
