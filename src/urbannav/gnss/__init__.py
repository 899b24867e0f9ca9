"""GNSS from the city's geometry (issue 13): where and when (WGS-84, GPS time),
constellations and almanacs, satellite orbits, visibility with line of sight and NLOS
reflections against the buildings, pseudoranges, the receiver's weighted least-squares fix
with DOP and covariance, and filter measurement models (loose and tight coupling).
See docs/gnss.md."""

from urbannav.gnss.almanac import (
    Almanac,
    constellation,
    nominal_galileo,
    nominal_gps,
    read_almanac,
    read_sem,
    read_yuma,
    write_yuma,
)
from urbannav.gnss.frames import (
    DEFAULT_EPOCH,
    DEFAULT_ORIGIN,
    Origin,
    city_origin,
    ecef_to_geodetic,
    ecef_to_local,
    geodetic_to_ecef,
    local_to_ecef,
    utc_to_gps_seconds,
)
from urbannav.gnss.orbits import OrbitSet, orbit_set, sat_ecef, sat_local
from urbannav.gnss.receiver import DOP, Fix, dop, pseudoranges, sigma_el_m, wls_fix
from urbannav.gnss.sky import Sky, sky_at
from urbannav.gnss.visibility import Scene, Visibility, scene_from_city, visibility_batch

__all__ = [
    "DEFAULT_EPOCH",
    "DEFAULT_ORIGIN",
    "DOP",
    "Almanac",
    "Fix",
    "OrbitSet",
    "Origin",
    "Scene",
    "Sky",
    "Visibility",
    "city_origin",
    "constellation",
    "dop",
    "ecef_to_geodetic",
    "ecef_to_local",
    "geodetic_to_ecef",
    "local_to_ecef",
    "nominal_galileo",
    "nominal_gps",
    "orbit_set",
    "pseudoranges",
    "read_almanac",
    "read_sem",
    "read_yuma",
    "sat_ecef",
    "sat_local",
    "scene_from_city",
    "sigma_el_m",
    "sky_at",
    "utc_to_gps_seconds",
    "visibility_batch",
    "wls_fix",
    "write_yuma",
]
