"""A reduced-order model of what the buildings do to the wind (not in the paper; off by default).

Assumptions (docs/wind.md, docs/paper-notes.md), after the street-canyon literature:

* Below roof height in a street canyon the mean flow is channelled along the street and the
  cross-street component is largely replaced by the canyon vortex, whose mean cross-street
  velocity at mid-width is small (Oke 1988, Energy and Buildings 11; Dobre et al. 2005, Atmos.
  Environ. 39, DAPPLE intersection measurements; Soulhac, Perkins & Salizzoni 2008,
  Boundary-Layer Meteorol. 126, along-canyon velocity for any wind direction). The model keeps
  only the mean: in the street frame (along ``a``, cross ``c``) of the free-stream wind,
  ``a' = k_a a``, ``c' = k_c c`` with ``k_a = 1 - lambda (1 - along_factor)`` and
  ``k_c = 1 - lambda (1 - cross_factor)``.
* ``lambda`` in [0, 1] is the sheltering at the aircraft. Its target ``lambda*`` is a table by
  the position's ALT/SL class (Figs. 8-9): fully sheltered (1) in a canyon (SL-1) below the
  shortest building (ALT-3), half (0.5) in a canyon between the shortest and the tallest
  (ALT-2), exposed (0) in intersections (SL-2), one-sided streets (SL-3) and above the roofs
  (ALT-1). Crossing an intersection or leaving a canyon exposes the aircraft to the free-stream
  cross component over a short distance ``ell`` (the exposure length): ``lambda`` relaxes to
  its target along the ground track, ``d lambda / ds = (lambda* - lambda) / ell``, exactly over
  one step of ground distance ``s = |v_g| dt``:
  ``lambda_{k+1} = lambda* + (lambda_k - lambda*) exp(-s / ell)``. This is the sudden change
  of direction of Sec. VI over ``ell`` rather than a discontinuity.
* The street direction is the commanded track (``psi`` of the guidance plan): the paths of the
  paper's tests and the routes follow the streets.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from urbannav.vehicle.dynamics import sincos

#: default sheltering target by [ALT-1][SL-1] (rows ALT-1..3, columns SL-1 canyon, SL-2
#: intersection, SL-3 one-sided street)
DEFAULT_SHELTER = ((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0))


class UrbanParams(NamedTuple):
    """``along_factor``, ``cross_factor`` (sheltered multipliers of the along/cross-street
    components), ``exposure_length_m`` (ell), ``shelter`` (3, 3) target table by [ALT-1][SL-1]."""

    along_factor: float
    cross_factor: float
    exposure_length_m: float
    shelter: tuple


def shelter_target(params: UrbanParams, alt_class, sl_class, dtype):
    """``lambda*`` at a position of classes ``alt_class``, ``sl_class`` (int, 1..3)."""
    table = jnp.asarray(params.shelter, dtype)
    return table[jnp.clip(alt_class - 1, 0, 2), jnp.clip(sl_class - 1, 0, 2)]


def relax(lam, target, ground_dist_m, exposure_length_m: float):
    """``lambda* + (lambda - lambda*) exp(-s / ell)``: the exposure lag over ``s`` metres."""
    return target + (lam - target) * jnp.exp(-ground_dist_m / exposure_length_m)


def apply(wind_ne, street_psi, lam, params: UrbanParams):
    """The free-stream horizontal wind ``wind_ne (2,)`` after the canyon, at sheltering ``lam``
    for a street of direction ``street_psi`` (rad from north): ``(2,)``."""
    s, c = sincos(street_psi)
    a = wind_ne[0] * c + wind_ne[1] * s  # along the street
    x = -wind_ne[0] * s + wind_ne[1] * c  # across (to the right)
    ka = 1.0 - lam * (1.0 - params.along_factor)
    kc = 1.0 - lam * (1.0 - params.cross_factor)
    a, x = ka * a, kc * x
    return jnp.stack([a * c - x * s, a * s + x * c])
