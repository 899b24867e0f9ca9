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
so their programs are unchanged.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from urbannav.sensors.schedule import Schedule, is_acquisition, is_arrival, slot_of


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
    :class:`~urbannav.sensors.schedule.Capacity`; ``push``/``read`` then take a traced
    schedule)."""
    n = length(schedule) if ring is None else int(ring)
    if n < length(schedule):
        raise ValueError(f"delay line of {n} entries, the schedule needs {length(schedule)}")
    ring = jax.tree_util.tree_map(lambda a: jnp.zeros((n, *a.shape), a.dtype), aux)
    return DelayLine(jnp.zeros((n, m), dtype), jnp.ones((n, m), dtype), jnp.zeros((n,), bool), ring)


def push(line: DelayLine, schedule: Schedule, k, measure) -> DelayLine:
    """At step ``k`` (unbatched scan counter): if the sensor acquires, store ``measure()``'s
    ``(z (m,), sigma (m,), valid ()[, aux])`` in the entry of ``k``. ``measure`` is only
    evaluated (``lax.cond``) on acquisition steps."""
    n = line.valid.shape[0]

    def do(b: DelayLine) -> DelayLine:
        z, sigma, valid, *rest = measure()
        aux = rest[0] if rest else ()
        j = slot_of(schedule, k, n)
        return DelayLine(
            b.z.at[j].set(z.astype(b.z.dtype)),
            b.sigma.at[j].set(sigma.astype(b.sigma.dtype)),
            b.valid.at[j].set(valid),
            jax.tree_util.tree_map(lambda r, a: r.at[j].set(a.astype(r.dtype)), b.aux, aux),
        )

    return lax.cond(is_acquisition(schedule, k), do, lambda b: b, line)


def read(line: DelayLine, schedule: Schedule, k) -> Arrival:
    """The measurement arriving at step ``k`` (acquired at ``k - d``); ``valid`` False if none."""
    n = line.valid.shape[0]
    j = slot_of(schedule, jnp.asarray(k) - schedule.delay_steps, n)
    aux = jax.tree_util.tree_map(lambda a: a[j], line.aux)
    return Arrival(line.z[j], line.sigma[j], line.valid[j] & is_arrival(schedule, k), aux)
