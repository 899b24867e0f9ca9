"""The engine's delay line of one sensor: measurements in flight between acquisition and arrival.

A sensor with schedule ``(T, φ, d)`` (:mod:`urbannav.sensors.schedule`) acquires at
``k_a = φ + j T`` and its measurement arrives at ``k_a + d``. Within a step the acquisition is
stored before the arrival is read, so the acquisitions ``k - d .. k`` must all be held: a ring
of ``n = floor(d / T) + 1`` entries; acquisition ``k_a`` lives in entry
``schedule.slot_of(k_a, n)``, the same round robin as the filter's clone slots (which need
``ceil(d / T)``: a clone is taken after the step's arrival is fused).

Shapes: ``z (n, m)``, ``sigma (n, m)`` (the filter's 1-sigma at acquisition), ``valid (n,)``
bool, ``aux``: a pytree of ``(n, ...)`` arrays, the per-acquisition data a measurement model
stores with its measurement (e.g. the satellite positions and whitening of a GNSS
acquisition, :mod:`urbannav.sensors.types.gnss`); ``()`` (no leaves) for every other sensor,
so their programs are unchanged. The engine's sensor stage (:func:`urbannav.sensors.stage.sense`)
stores and reads the entries.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from urbannav.sensors.schedule import Schedule


class DelayLine(NamedTuple):
    """Ring buffer of one sensor's measurements in flight (see the module docstring)."""

    z: Any
    sigma: Any
    valid: Any
    aux: Any = ()


class Arrival(NamedTuple):
    """What reaches the filter at one step: ``z (m,)``, ``sigma (m,)``, ``valid ()`` (False when
    nothing arrives or the measurement was unavailable), ``aux`` the measurement model's
    per-acquisition pytree (``()`` for most sensors)."""

    z: Any
    sigma: Any
    valid: Any
    aux: Any = ()


def length(schedule: Schedule) -> int:
    """Entries of the ring: ``floor(d / T) + 1``."""
    return schedule.delay_steps // schedule.period_steps + 1


def empty(schedule: Schedule, m: int, dtype, aux: Any = (), ring: int | None = None) -> DelayLine:
    """An empty line for a sensor of ``m`` components; ``aux``: one acquisition's aux pytree
    (arrays or ``jax.ShapeDtypeStruct``), held as zeros with a leading ring axis. ``ring``:
    the number of entries when it is padded beyond ``length(schedule)`` (a study's
    :class:`~urbannav.sensors.schedule.Capacity`; the stage then takes a traced schedule)."""
    n = length(schedule) if ring is None else int(ring)
    if n < length(schedule):
        raise ValueError(f"delay line of {n} entries, the schedule needs {length(schedule)}")
    ring = jax.tree_util.tree_map(lambda a: jnp.zeros((n, *a.shape), a.dtype), aux)
    return DelayLine(jnp.zeros((n, m), dtype), jnp.ones((n, m), dtype), jnp.zeros((n,), bool), ring)
