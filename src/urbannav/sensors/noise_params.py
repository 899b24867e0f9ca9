"""Noise parameters of one sensor instance as arrays (a pytree the measurement models read)."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.sensors import types


class NoiseParams(NamedTuple):
    """Noise parameters of one instance as arrays (a pytree: may be traced or vmapped).

    sigma_table  (m, 3, 3)  1-sigma per measured component by [ALT-1, SL-1] (ones for a model
                            whose sigma follows from the geometry)
    available    (3, 3)     bool, a fix exists in class [ALT-1, SL-1]
    options      pytree     the model's own traced settings
                            (:meth:`~urbannav.sensors.types.base.SensorModel.traced_options`;
                            e.g. GNSS: NLOS option, coupling, elevation mask, sigma(el)
                            parameters, clock), ``()`` for a model without any
    """

    sigma_table: jax.Array
    available: jax.Array
    options: Any = ()


def noise_params(inst, dtype=None, *, filter: bool = False) -> NoiseParams:
    """The true (or, with ``filter``, the filter's) noise parameters of ``inst`` (a
    :class:`~urbannav.sensors.suite.SensorInstance`) as arrays of ``dtype`` (default: JAX's
    float): its ``sigma_table`` / ``filter_sigma_table`` ``(m, 3, 3)``, its availability
    ``(3, 3)`` and its model's traced options
    (:meth:`~urbannav.sensors.types.base.SensorModel.traced_options`). The engine's inputs
    (``Arrays.noise``), so that a study over noise levels and availability shares one program."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    table = inst.filter_sigma_table if filter else inst.sigma_table
    return NoiseParams(
        sigma_table=jnp.asarray(np.asarray(table, dtype=float), dtype),
        available=jnp.asarray(np.asarray(inst.availability, dtype=bool)),
        options=types.model(inst.model).traced_options(inst, dtype, filter),
    )
