"""Static schedules of delayed measurements and their clone slots (Sec. III.E, stochastic cloning).

A sensor with period ``T`` steps, phase ``φ`` and delay ``d`` steps acquires at steps
``k_a = φ + j T`` (``j = 0, 1, ...``) and its measurement arrives at ``k_a + d``. Within a filter
step the arrivals are fused first and the acquisitions cloned after, so a slot taken at ``k_a`` is
busy during ``[k_a, k_a + d)`` and free again at the arrival step. Acquisitions ``j`` and ``j + c``
use the same slot (round robin, slot ``j mod c``); they never overlap when ``c T ≥ d``, so the
smallest sufficient count is

    n_slots = ceil(d / T)   (0 when d = 0).

All predicates below take ``k`` as a (possibly traced) integer scalar and return bool scalars;
``T``, ``φ``, ``d`` are Python ints.
"""

from __future__ import annotations

import jax.numpy as jnp


def n_slots_for(period_steps: int, delay_steps: int) -> int:
    """``ceil(delay / period)`` clone slots (0 for an undelayed sensor)."""
    if delay_steps <= 0:
        return 0
    return -(-delay_steps // period_steps)


def is_acquisition(k, period_steps: int, phase_steps: int):
    """True when the sensor acquires at step ``k``: ``k ≥ φ`` and ``(k − φ) mod T = 0``."""
    k = jnp.asarray(k)
    return (k >= phase_steps) & (jnp.remainder(k - phase_steps, period_steps) == 0)


def is_arrival(k, period_steps: int, phase_steps: int, delay_steps: int):
    """True when a measurement acquired at ``k − d`` arrives at step ``k``."""
    return is_acquisition(jnp.asarray(k) - delay_steps, period_steps, phase_steps)


def slot_of(k_acq, period_steps: int, phase_steps: int, n_slots: int):
    """Slot ``((k_a − φ) div T) mod n_slots`` used by the acquisition at step ``k_a`` (int or traced).

    Returns the Python int ``0`` when ``n_slots == 1`` (static slot, cheaper indexing).
    """
    if n_slots == 1:
        return 0
    j = jnp.floor_divide(jnp.asarray(k_acq) - phase_steps, period_steps)
    return jnp.remainder(j, n_slots).astype(jnp.int32)
