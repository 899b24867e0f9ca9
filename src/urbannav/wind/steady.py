"""Steady wind with an optional logarithmic shear profile (neutral surface layer).

The scenario gives the wind at a reference height ``h_ref`` either as a vector
``(w_N, w_E)`` (m/s, the direction the air moves TO) or as a speed ``U`` and the direction it
blows FROM, ``chi`` (deg clockwise from north, meteorological convention)::

    (w_N, w_E) = -U (cos chi, sin chi)

With a roughness length ``z0`` the speed follows the neutral log law (e.g. Stull 1988,
Eq. 9.7.5f; the reference-height form used by MIL-HDBK-1797's low-altitude wind model)::

    w(h) = w(h_ref) ln(h / z0) / ln(h_ref / z0),   h clipped below at z0 (no wind at h <= z0)

without a roughness length the wind is uniform in height. The vertical component is zero.
"""

from __future__ import annotations

import math

import jax.numpy as jnp


def vector_from_speed(speed_mps: float, from_deg: float) -> tuple[float, float]:
    """``(w_N, w_E)`` (m/s) of a wind of ``speed_mps`` blowing FROM ``from_deg`` (deg from N)."""
    chi = math.radians(from_deg)
    return -speed_mps * math.cos(chi), -speed_mps * math.sin(chi)


def shear_factor(h_m, ref_height_m: float, roughness_m: float | None):
    """``ln(max(h, z0) / z0) / ln(h_ref / z0)`` (any shape; 1 when ``roughness_m`` is None)."""
    h = jnp.asarray(h_m)
    if roughness_m is None:
        return jnp.ones_like(h)
    z0 = jnp.asarray(roughness_m, h.dtype)
    return jnp.log(jnp.maximum(h, z0) / z0) / jnp.log(jnp.asarray(ref_height_m, h.dtype) / z0)


def steady_ned(h_m, base_ne, ref_height_m: float, roughness_m: float | None):
    """The steady wind (3,) ``(w_N, w_E, 0)`` at height ``h_m`` (scalar) for the reference-height
    vector ``base_ne (2,)`` (m/s)."""
    h = jnp.asarray(h_m)
    f = shear_factor(h, ref_height_m, roughness_m)
    b = jnp.asarray(base_ne, h.dtype)
    return jnp.stack([b[0] * f, b[1] * f, jnp.zeros_like(f)])
