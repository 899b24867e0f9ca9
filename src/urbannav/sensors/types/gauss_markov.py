"""First-order Gauss-Markov error processes of the drifting sensors (barometer, magnetometer).

A bias ``b`` with stationary 1-sigma ``sigma`` and correlation time ``tau``::

    db/dt = -b / tau + w,   E[w w'] = (2 sigma^2 / tau) delta(t - t')

sampled exactly at acquisitions ``period`` apart: ``b_{j+1} = phi b_j + sqrt(1 - phi^2) sigma
e_j``, ``phi = exp(-period / tau)``, ``e_j ~ N(0, 1)``, and started from the stationary law
``b_0 ~ N(0, sigma^2)``, so ``Var b_j = sigma^2`` at every acquisition and ``E[b_j b_{j+n}] =
sigma^2 phi^n`` (the autocorrelation ``exp(-|Delta t| / tau)``). Pure JAX, shapes ``(m,)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gm_init(key, sigma, shape, dtype):
    """``b_0 ~ N(0, sigma^2)`` of shape ``shape`` (the stationary law)."""
    return jnp.asarray(sigma, dtype) * jax.random.normal(key, shape, dtype)


def gm_step(b, key, sigma, tau_s, period_s):
    """One exact step over ``period_s``: ``phi b + sqrt(1 - phi^2) sigma e``."""
    dtype = b.dtype
    phi = jnp.exp(-jnp.asarray(period_s, dtype) / jnp.asarray(tau_s, dtype))
    e = jax.random.normal(key, b.shape, dtype)
    return phi * b + jnp.sqrt(1.0 - phi * phi) * jnp.asarray(sigma, dtype) * e
