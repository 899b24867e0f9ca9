"""Noise parameters of one sensor instance as arrays (a pytree the measurement models read)."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax


class NoiseParams(NamedTuple):
    """Noise parameters of one instance as arrays (a pytree: may be traced or vmapped).

    sigma_table  (m, 3, 3)  1-sigma per measured state by [ALT-1, SL-1] (unused for vision)
    available    (3, 3)     bool, a fix exists in class [ALT-1, SL-1]
    pixel_sigma  ()         vision: sigma_OF_pixels, px/frame (0 for other sensors)
    flow_scale   ()         vision: FR * pixel_pitch / f, 1/s, so sigma = pixel_sigma*flow_scale*L
    max_range_m  ()         vision: no measurement beyond this wall distance
    options      pytree     a model's own traced settings (its type module's optional
                            ``traced_options(inst, dtype, filter)``; e.g. GNSS: NLOS option,
                            coupling, elevation mask, sigma(el) parameters, clock), ``()``
                            for the others
    """

    sigma_table: jax.Array
    available: jax.Array
    pixel_sigma: jax.Array
    flow_scale: jax.Array
    max_range_m: jax.Array
    options: Any = ()
