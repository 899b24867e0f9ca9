"""Where and when: WGS-84 frames and GPS time (set-up and JAX, dtype-generic).

Frames
------
- ECEF: WGS-84 Earth-centred, Earth-fixed, metres.
- geodetic: latitude ``lat_deg``, longitude ``lon_deg`` (east positive), ellipsoidal height
  ``h_m`` above the WGS-84 ellipsoid (a = 6378137 m, f = 1/298.257223563; NIMA TR8350.2).
- local: the city's frame ``(x_N, x_E, h)`` = (north, east, up) of the tangent plane at the
  :class:`Origin` (``urbannav.states``: x_N north, x_E east, h up). ENU = (x_E, x_N, h) and
  NED = (x_N, x_E, -h) are the same frame in other orders.

Maths (closed form):

- geodetic -> ECEF: ``N = a / sqrt(1 - e^2 sin^2 lat)``,
  ``X = (N + h) cos lat cos lon``, ``Y = (N + h) cos lat sin lon``, ``Z = (N (1 - e^2) + h) sin lat``.
- ECEF -> geodetic: Heikkinen (1982), "Geschlossene Formeln zur Berechnung raeumlicher
  geodaetischer Koordinaten aus rechtwinkligen Koordinaten", Z. Vermess. 107, 207-211
  (the closed-form solution of the quartic; as given in J. Zhu, IEEE TAES 30(3), 1994).
- ECEF -> local: ``[x_N, x_E, h]^T = R (X - X0)`` with rows
  ``n = [-sin lat cos lon, -sin lat sin lon, cos lat]``, ``e = [-sin lon, cos lon, 0]``,
  ``u = [cos lat cos lon, cos lat sin lon, sin lat]`` at the origin (Groves 2013, Sec. 2.4).

Loaded cities (``urbannav.city.load``) are stored in a transverse Mercator projection centred
on the data (scale 1); within a few kilometres of the centre it differs from this tangent
frame by less than the building data's own accuracy (scale error ~ x^2 / (2 R^2) ~ 1e-8 at
1 km, the ground's drop below the tangent plane 0.08 m at 1 km), so the two are used as one.

Time
----
GPS time counts SI seconds from 1980-01-06T00:00:00 UTC, without leap seconds:
``GPS = UTC + (TAI - UTC) - 19 s``; the table below is IERS Bulletin C (TAI - UTC = 37 s,
GPS - UTC = 18 s since 2017-01-01). Epochs after the last entry use the last offset (no
future leap second is announced). Accepted UTC epochs: 1980-01-06 to 2100-01-01.
"""

from __future__ import annotations

import datetime as _dt
import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError

#: WGS-84 semi-major axis (m), flattening, first eccentricity squared (NIMA TR8350.2, Table 3.1).
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: Earth rotation rate (rad/s) and GM (m^3/s^2) as IS-GPS-200 defines them for the user algorithm.
OMEGA_E_RADPS = 7.2921151467e-5
MU_GPS_M3PS2 = 3.986005e14
#: Galileo's GM (Galileo OS SIS ICD, Table 58).
MU_GAL_M3PS2 = 3.986004418e14
C_MPS = 299792458.0
SECONDS_PER_WEEK = 604800.0

GPS_EPOCH = _dt.datetime(1980, 1, 6, tzinfo=_dt.UTC)
EPOCH_MIN = GPS_EPOCH
EPOCH_MAX = _dt.datetime(2100, 1, 1, tzinfo=_dt.UTC)

#: (UTC date from which it holds, GPS - UTC in s): IERS Bulletin C leap seconds since 1980.
LEAP_SECONDS = (
    ((1980, 1, 6), 0),
    ((1981, 7, 1), 1),
    ((1982, 7, 1), 2),
    ((1983, 7, 1), 3),
    ((1985, 7, 1), 4),
    ((1988, 1, 1), 5),
    ((1990, 1, 1), 6),
    ((1991, 1, 1), 7),
    ((1992, 7, 1), 8),
    ((1993, 7, 1), 9),
    ((1994, 7, 1), 10),
    ((1996, 1, 1), 11),
    ((1997, 7, 1), 12),
    ((1999, 1, 1), 13),
    ((2006, 1, 1), 14),
    ((2009, 1, 1), 15),
    ((2012, 7, 1), 16),
    ((2015, 7, 1), 17),
    ((2017, 1, 1), 18),
)


class Origin(NamedTuple):
    """Geodetic origin of a city's local frame: ``lat_deg``, ``lon_deg`` (east +), ``h_m``
    (ellipsoidal)."""

    lat_deg: float
    lon_deg: float
    h_m: float = 0.0


#: Origin for generated cities: Ann Arbor, Michigan (the authors' university), ellipsoidal
#: height about 222 m (256 m above sea level, geoid undulation about -34 m; approximate).
DEFAULT_ORIGIN = Origin(42.2808, -83.7430, 222.0)

#: Default epoch of the maps and examples.
DEFAULT_EPOCH = "2024-06-01T12:00:00Z"


def check_origin(origin, *, field: str = "origin", file: str = "") -> Origin:
    """An :class:`Origin` from ``(lat_deg, lon_deg[, h_m])``; InputError when out of range."""
    try:
        vals = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise InputError(
            "origin must be (lat_deg, lon_deg[, h_m])", field=field, file=file, value=origin
        ) from None
    if len(vals) not in (2, 3):
        raise InputError(
            "origin must be (lat_deg, lon_deg[, h_m])", field=field, file=file, value=origin
        )
    lat, lon = vals[0], vals[1]
    h = vals[2] if len(vals) == 3 else 0.0
    names = ("lat_deg", "lon_deg", "h_m")
    for name, v in zip(names, (lat, lon, h), strict=True):
        if not math.isfinite(v):
            raise InputError("must be finite", field=f"{field}.{name}", file=file, value=v)
    if not -90.0 <= lat <= 90.0:
        raise InputError(
            "latitude must be in [-90, 90] deg", field=f"{field}.lat_deg", file=file, value=lat
        )
    if not -180.0 <= lon <= 360.0:
        raise InputError(
            "longitude must be in [-180, 360] deg", field=f"{field}.lon_deg", file=file, value=lon
        )
    if not -1000.0 <= h <= 10000.0:
        raise InputError(
            "ellipsoidal height must be in [-1000, 10000] m",
            field=f"{field}.h_m",
            file=file,
            value=h,
        )
    return Origin(lat, lon, h)


def city_origin(city, default: Origin = DEFAULT_ORIGIN, h_m: float = 0.0) -> Origin:
    """The origin of a City: its ``origin_lonlat`` (loaded data, ellipsoidal height ``h_m``)
    or ``default`` for generated cities (NaN origin)."""
    ll = np.asarray(city.origin_lonlat, dtype=float)
    if ll.shape == (2,) and np.all(np.isfinite(ll)):
        return check_origin((ll[1], ll[0], h_m), field="city.origin_lonlat")
    return check_origin(default)


# ---------------------------------------------------------------- geodetic <-> ECEF <-> local
def geodetic_to_ecef(lat_deg, lon_deg, h_m):
    """(lat_deg (...), lon_deg (...), h_m (...)) -> ECEF (..., 3) m (closed form, module doc)."""
    lat = jnp.deg2rad(jnp.asarray(lat_deg))
    lon = jnp.deg2rad(jnp.asarray(lon_deg))
    h = jnp.asarray(h_m)
    s, c = jnp.sin(lat), jnp.cos(lat)
    n = WGS84_A_M / jnp.sqrt(1.0 - WGS84_E2 * s * s)
    return jnp.stack(
        [(n + h) * c * jnp.cos(lon), (n + h) * c * jnp.sin(lon), (n * (1.0 - WGS84_E2) + h) * s],
        axis=-1,
    )


def ecef_to_geodetic(xyz):
    """ECEF (..., 3) m -> (lat_deg, lon_deg, h_m), each (...): Heikkinen's closed form.

    With ``r = sqrt(X^2 + Y^2)``, ``e'^2 = (a^2 - b^2)/b^2``, ``F = 54 b^2 Z^2``,
    ``G = r^2 + (1 - e^2) Z^2 - e^2 (a^2 - b^2)``, ``c = e^4 F r^2 / G^3``,
    ``s = cbrt(1 + c + sqrt(c^2 + 2c))``, ``P = F / (3 (s + 1/s + 1)^2 G^2)``,
    ``Q = sqrt(1 + 2 e^4 P)``,
    ``r0 = -P e^2 r/(1+Q) + sqrt(a^2/2 (1 + 1/Q) - P (1 - e^2) Z^2/(Q (1+Q)) - P r^2/2)``,
    ``U = sqrt((r - e^2 r0)^2 + Z^2)``, ``V = sqrt((r - e^2 r0)^2 + (1 - e^2) Z^2)``,
    ``z0 = b^2 Z/(a V)``: ``h = U (1 - b^2/(a V))``, ``lat = atan((Z + e'^2 z0)/r)``,
    ``lon = atan2(Y, X)``. Valid away from the Earth's centre (|xyz| > ~50 km).
    """
    xyz = jnp.asarray(xyz)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    a, b, e2 = WGS84_A_M, WGS84_B_M, WGS84_E2
    ep2 = (a * a - b * b) / (b * b)
    r = jnp.sqrt(x * x + y * y)
    F = 54.0 * b * b * z * z
    G = r * r + (1.0 - e2) * z * z - e2 * (a * a - b * b)
    c = e2 * e2 * F * r * r / (G * G * G)
    s = jnp.cbrt(1.0 + c + jnp.sqrt(c * c + 2.0 * c))
    P = F / (3.0 * (s + 1.0 / s + 1.0) ** 2 * G * G)
    Q = jnp.sqrt(1.0 + 2.0 * e2 * e2 * P)
    r0 = -P * e2 * r / (1.0 + Q) + jnp.sqrt(
        jnp.maximum(
            0.5 * a * a * (1.0 + 1.0 / Q)
            - P * (1.0 - e2) * z * z / (Q * (1.0 + Q))
            - 0.5 * P * r * r,
            0.0,
        )
    )
    U = jnp.sqrt((r - e2 * r0) ** 2 + z * z)
    V = jnp.sqrt((r - e2 * r0) ** 2 + (1.0 - e2) * z * z)
    z0 = b * b * z / (a * V)
    h = U * (1.0 - b * b / (a * V))
    lat = jnp.arctan2(z + ep2 * z0, r)
    lon = jnp.arctan2(y, x)
    return jnp.rad2deg(lat), jnp.rad2deg(lon), h


def rot_ecef_to_local(lat_deg, lon_deg):
    """Rotation ``R (3, 3)`` taking ECEF vectors to local (north, east, up) at (lat, lon)."""
    lat = jnp.deg2rad(jnp.asarray(lat_deg))
    lon = jnp.deg2rad(jnp.asarray(lon_deg))
    sl, cl, so, co = jnp.sin(lat), jnp.cos(lat), jnp.sin(lon), jnp.cos(lon)
    zero = jnp.zeros_like(sl)
    return jnp.stack(
        [
            jnp.stack([-sl * co, -sl * so, cl]),
            jnp.stack([-so, co, zero]),
            jnp.stack([cl * co, cl * so, sl]),
        ]
    )


def ecef_to_local(xyz, origin: Origin):
    """ECEF (..., 3) -> city local ``(x_N, x_E, h)`` (..., 3) about ``origin`` (module doc)."""
    xyz = jnp.asarray(xyz)
    dtype = jnp.result_type(xyz.dtype, jnp.float32)
    x0 = geodetic_to_ecef(*[jnp.asarray(v, dtype) for v in origin])
    R = rot_ecef_to_local(jnp.asarray(origin[0], dtype), jnp.asarray(origin[1], dtype))
    return (xyz - x0) @ R.T


def local_to_ecef(local, origin: Origin):
    """City local ``(x_N, x_E, h)`` (..., 3) -> ECEF (..., 3) (inverse of :func:`ecef_to_local`)."""
    local = jnp.asarray(local)
    dtype = jnp.result_type(local.dtype, jnp.float32)
    x0 = geodetic_to_ecef(*[jnp.asarray(v, dtype) for v in origin])
    R = rot_ecef_to_local(jnp.asarray(origin[0], dtype), jnp.asarray(origin[1], dtype))
    return local @ R + x0


def local_to_enu(local):
    """``(x_N, x_E, h)`` -> ENU ``(e, n, u)`` (..., 3)."""
    local = jnp.asarray(local)
    return jnp.stack([local[..., 1], local[..., 0], local[..., 2]], axis=-1)


def local_to_ned(local):
    """``(x_N, x_E, h)`` -> NED ``(n, e, d)`` (..., 3)."""
    local = jnp.asarray(local)
    return jnp.stack([local[..., 0], local[..., 1], -local[..., 2]], axis=-1)


def az_el(local_vec):
    """Azimuth (from north towards east) and elevation (rad) of local vectors (..., 3)."""
    v = jnp.asarray(local_vec)
    horiz = jnp.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    return jnp.arctan2(v[..., 1], v[..., 0]) % (2 * jnp.pi), jnp.arctan2(v[..., 2], horiz)


# ------------------------------------------------------------------------------------- time
def parse_epoch(value, *, field: str = "epoch", file: str = "") -> _dt.datetime:
    """A timezone-aware UTC datetime from ISO 8601 text (``2024-06-01T12:00:00Z``; no zone =
    UTC) or a datetime; InputError outside 1980-01-06 .. 2100-01-01."""
    if isinstance(value, _dt.datetime):
        t = value
    else:
        text = str(value).strip()
        try:
            t = _dt.datetime.fromisoformat(text.replace("Z", "+00:00").replace("z", "+00:00"))
        except ValueError:
            raise InputError(
                "not an ISO 8601 UTC time such as 2024-06-01T12:00:00Z",
                field=field,
                file=file,
                value=value,
            ) from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    t = t.astimezone(_dt.UTC)
    if not EPOCH_MIN <= t < EPOCH_MAX:
        raise InputError(
            "epoch must be between 1980-01-06 and 2100-01-01 UTC",
            field=field,
            file=file,
            value=t.isoformat(),
        )
    return t


def gps_minus_utc_s(t_utc: _dt.datetime) -> int:
    """Leap seconds GPS - UTC in force at ``t_utc`` (:data:`LEAP_SECONDS`)."""
    off = 0
    for (y, m, d), n in LEAP_SECONDS:
        if t_utc >= _dt.datetime(y, m, d, tzinfo=_dt.UTC):
            off = n
    return off


def utc_to_gps_seconds(value, *, field: str = "epoch", file: str = "") -> float:
    """Seconds of GPS time since 1980-01-06T00:00:00 (float, NumPy; ms resolution kept)."""
    t = parse_epoch(value, field=field, file=file)
    return (t - GPS_EPOCH).total_seconds() + gps_minus_utc_s(t)


def gps_week_tow(gps_s: float) -> tuple[int, float]:
    """(full GPS week, seconds of week) of GPS seconds."""
    week = int(gps_s // SECONDS_PER_WEEK)
    return week, float(gps_s - week * SECONDS_PER_WEEK)
