"""Standard normal draws from Threefry-2x32 words, fused by XLA into their consumers.

The ensemble filter's only source of noise (:mod:`urbannav.filters.enkf`: process noise and
perturbed observations, ``docs/performance.md``). :func:`threefry_words` is Threefry-2x32 with
20 rounds (Salmon et al. 2011, "Parallel random numbers: as easy as 1, 2, 3") written with plain
integer operations, equal bit for bit to ``jax.extend.random.threefry_2x32``;
:func:`standard_normal` turns the words into ``N(0, 1)`` draws by ``jax.random.normal``'s
transform.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax


def _threefry_key_data(key):
    """``(2,)`` uint32 words of a threefry key (typed or raw), or None for another PRNG."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if str(jax.random.key_impl(key)) != "threefry2x32":
            return None
        return jax.random.key_data(key)
    if key.dtype == jnp.uint32 and key.shape == (2,):
        if jax.config.jax_default_prng_impl != "threefry2x32":
            return None
        return key
    return None


_THREEFRY_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _rotl(v, r: int):
    return (v << np.uint32(r)) | (v >> np.uint32(32 - r))


def threefry_words(kd, n: int) -> jnp.ndarray:
    """``threefry_2x32(kd, 0, 1, ..., n - 1)``: ``n`` uint32 words, bit for bit.

    Threefry-2x32 with 20 rounds (Salmon et al. 2011) written with plain integer ops, so that XLA
    fuses it (and the float transform after it) into its consumers; JAX's own lowering on CPU is
    a rolled while loop (five iterations, state copies) per call. Block ``j`` encrypts the
    counter pair ``(j, j + h)``, ``h = ceil(n / 2)``; its two words are output words ``j`` and
    ``j + h`` (for odd ``n`` the last pair is ``(h - 1, 0)``), as in
    ``jax.extend.random.threefry_2x32``.
    """
    h = -(-n // 2)
    k0, k1 = kd[0], kd[1]
    ks = (k0, k1, k0 ^ k1 ^ np.uint32(0x1BD11BDA))
    x0 = lax.iota(jnp.uint32, h)
    x1 = x0 + np.uint32(h)
    if n % 2:  # JAX pads an odd count with a zero counter
        x1 = jnp.where(x1 == np.uint32(n), np.uint32(0), x1)
    x0 = x0 + ks[0]
    x1 = x1 + ks[1]
    for i in range(5):
        for r in _THREEFRY_ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = x0 ^ _rotl(x1, r)
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return jnp.concatenate([x0, x1])[:n]


def standard_normal(key, shape: tuple[int, ...], dtype) -> jnp.ndarray:
    """``N(0, 1)`` draws of ``shape`` and float ``dtype``; the ENKF's only source of noise.

    Same transform as ``jax.random.normal`` (``sqrt(2) erfinv(u)``, ``u`` uniform on
    ``(-1, 1)`` from the top 23 / 52 bits of a 32 / 64-bit word), but the words come straight
    from ``threefry_2x32(key, 0, 1, ..., n - 1)`` with both halves of every block used: 3x
    cheaper on CPU than the partitionable ``jax.random.bits`` (which spends a whole block per
    word). Keys of another PRNG implementation, and other float widths, fall back to
    ``jax.random.normal``. A different stream than ``jax.random.normal(key, ...)``.
    """
    dtype = jnp.dtype(dtype)
    kd = _threefry_key_data(key)
    if kd is None or dtype not in (jnp.float32, jnp.float64):
        return jax.random.normal(key, shape, dtype)
    n = math.prod(shape)
    if dtype == jnp.float64:
        w = threefry_words(kd, 2 * n)
        bits = (w[:n].astype(jnp.uint64) << 32) | w[n:].astype(jnp.uint64)
        bits = (bits >> 12) | jnp.uint64(0x3FF0000000000000)
    else:
        bits = threefry_words(kd, n)
        bits = (bits >> 9) | jnp.uint32(0x3F800000)
    u01 = lax.bitcast_convert_type(bits, dtype) - 1.0  # [0, 1)
    lo = np.nextafter(np.asarray(-1.0, dtype), np.asarray(0.0, dtype))
    u = jnp.maximum(lo, u01 * (1.0 - lo) + lo)  # (-1, 1)
    return (math.sqrt(2.0) * lax.erf_inv(u)).reshape(shape)
