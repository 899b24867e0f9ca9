"""Where and when a scenario flies: the city's geodetic origin, the UTC epoch of ``t = 0`` and
the clock step (set-up, plain Python; the GNSS sensor binds its satellites with it).

Origin: ``[city] origin = [lat_deg, lon_deg, h_m]`` when given; otherwise a loaded city's own
(``City.origin_lonlat`` from the data, ellipsoidal height 0 m: OSM/GeoJSON have none) and
:data:`~urbannav.gnss.frames.DEFAULT_ORIGIN` (Ann Arbor, 42.2808 N, 83.7430 W, 222 m) for
generated cities. Epoch: ``[montecarlo] epoch`` (ISO 8601 UTC, default
``2024-06-01T12:00:00Z``); step ``k`` of the integer clock is ``epoch + k dt_s``.
"""

from __future__ import annotations

from typing import NamedTuple

from urbannav.gnss.frames import Origin, check_origin, city_origin


class Site(NamedTuple):
    """``origin`` (:class:`~urbannav.gnss.frames.Origin`), ``epoch`` (ISO UTC text of t = 0),
    ``dt_s`` (the clock step)."""

    origin: Origin
    epoch: str
    dt_s: float


def site_for(scenario, city) -> Site:
    """The :class:`Site` of a validated scenario flying over ``city`` (module doc)."""
    given = scenario.city.origin
    origin = check_origin(given, field="city.origin") if given is not None else city_origin(city)
    return Site(origin, scenario.montecarlo.epoch, float(scenario.montecarlo.dt_s))
