"""PRNG streams of the sensors: one per sensor instance, keyed by its NAME.

    sensor_key      = fold_in(fold_in(run_key, SENSOR_DOMAIN), name_hash(name))
    acquisition_key = fold_in(sensor_key, k)          (k = acquisition step)
    state_key       = fold_in(sensor_key, STATE_DOMAIN)  (an error process with memory:
                      its initial draw; its step at acquisition k: fold_in(state_key, k))

so a sensor's noise sequence depends only on the run key, its own name and the acquisition
steps: adding, removing or reordering other sensors never changes it. ``name_hash`` is a stable
32-bit hash (BLAKE2s of the UTF-8 name), not Python's salted ``hash``.
"""

from __future__ import annotations

import hashlib

import jax

#: Separates the sensors' streams from other users of the run key (filters, initial state).
SENSOR_DOMAIN = int.from_bytes(hashlib.blake2s(b"urbannav.sensors").digest()[:4], "little") >> 1


#: The state stream of a sensor (beyond any acquisition step, which is below 2**31 - 2**24)
STATE_DOMAIN = 2**31 - 1


def name_hash(name: str) -> int:
    """Stable hash of a sensor instance name, in ``[0, 2**31)`` (fits ``fold_in``'s uint32)."""
    return int.from_bytes(hashlib.blake2s(name.encode("utf-8")).digest()[:4], "little") >> 1


def sensor_key(run_key: jax.Array, name: str) -> jax.Array:
    """The PRNG key of sensor instance ``name`` in the run of ``run_key`` (jit/vmap-safe)."""
    return jax.random.fold_in(jax.random.fold_in(run_key, SENSOR_DOMAIN), name_hash(name))


def acquisition_key(sensor_key_: jax.Array, k) -> jax.Array:
    """The key of the measurement acquired at step ``k`` (int, may be traced)."""
    return jax.random.fold_in(sensor_key_, k)


def state_key(sensor_key_: jax.Array) -> jax.Array:
    """The key of sensor's error-process state (its initial draw; ``fold_in(state_key, k)``
    its step at acquisition ``k``): a stream of its own, so the white noise draws of a sensor
    are the same with or without a drifting bias."""
    return jax.random.fold_in(sensor_key_, STATE_DOMAIN)
