"""Set-up glue: the satellites of a city's sky at an epoch (NumPy in, JAX arrays out).

``sky_at(city, epoch, constellation=..., almanac=None, origin=None)`` resolves the origin
(the city's own for loaded data, :data:`~urbannav.gnss.frames.DEFAULT_ORIGIN` for generated
cities), the almanac (a nominal constellation or a YUMA/SEM file), the orbit terms at the
epoch, and returns a :class:`Sky` whose ``positions(t_s)`` gives the local satellite positions
``(..., ns, 3)`` at ``t_s`` seconds after the epoch (pure JAX).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from urbannav.gnss.almanac import Almanac, read_almanac
from urbannav.gnss.almanac import constellation as _constellation
from urbannav.gnss.frames import (
    Origin,
    check_origin,
    city_origin,
    gps_week_tow,
    utc_to_gps_seconds,
)
from urbannav.gnss.orbits import OrbitSet, orbit_set, sat_local


class Sky(NamedTuple):
    """Orbits at the epoch, the origin, the almanac and the epoch's GPS seconds."""

    orbits: OrbitSet
    origin: Origin
    almanac: Almanac
    epoch_gps_s: float

    def positions(self, t_s=0.0):
        """Local satellite positions ``(..., ns, 3)`` m at ``t_s (...)`` s after the epoch."""
        return sat_local(self.orbits, t_s, self.origin)

    @property
    def healthy(self):
        return self.orbits.healthy


def sky_at(city, epoch, *, constellation: str = "gps", almanac: str | None = None,
           origin=None, dtype=jnp.float64) -> Sky:  # fmt: skip
    """The :class:`Sky` over ``city`` at ``epoch`` (ISO UTC text or datetime)."""
    t = utc_to_gps_seconds(epoch)
    org = city_origin(city) if origin is None else check_origin(origin)
    if almanac is not None:
        alm = read_almanac(almanac, near_week=gps_week_tow(t)[0])
        file = str(almanac)
    else:
        alm = _constellation(constellation, epoch)
        file = ""
    return Sky(orbit_set(alm, t, dtype=dtype, file=file), org, alm, t)
