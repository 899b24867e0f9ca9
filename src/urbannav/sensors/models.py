"""Measurement models: z = H x + v, v ~ N(0, diag(sigma^2))  (Eq. 4).

``H`` is a selection: ``H x = x[inst.idx]`` (``m`` measured states, Table 1). The sigma of
each measured state comes from a ``(m, 3, 3)`` table indexed by the ALT/SL class at the TRUE
position (Table 2 layout; Tables 5, 6 for GPS and LTE; constant tables for AHRS, ADS, IMU and
the composites). The vision optical-flow sensor measures V_T with the sigma of Eqs. 5-6,

    W = L d / f,   d = HR * pixel_pitch                                   (Eq. 5)
    sigma_OF = sigma_px * FR * W / HR = sigma_px * FR * L * pixel_pitch / f   (Eq. 6)

with L the distance to the wall on the camera's own side (``mount``).

Everything here is a pure function, jit/vmap-able; the sensor instance is static (closed over
or a static argument) and its noise parameters are turned into arrays of ``x_true``'s dtype.
Availability is a mask: no Python branching on traced values.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp

from urbannav.sensors import noise as _noise
from urbannav.sensors import schedule as _schedule

if TYPE_CHECKING:
    from collections.abc import Iterable

    from urbannav.sensors.suite import SensorInstance


class Env(NamedTuple):
    """The environment at the TRUE position (computed by the engine from the city).

    All fields are scalars per run (any batch shape works under ``vmap``).
    """

    alt_class: Any  #: int32 in 1..3 (Fig. 8): 1 above the tallest building, 3 below the shortest
    sl_class: Any  #: int32 in 1..3 (Fig. 9): 1 canyon, 2 intersection, 3 one-sided street
    wall_left_m: Any  #: float, perpendicular distance to the wall on the left; inf if none
    wall_right_m: Any  #: float, distance to the wall on the right; inf if none
    in_intersection: Any  #: bool


def make_env(
    alt_class, sl_class, wall_left_m=math.inf, wall_right_m=math.inf, in_intersection=None
) -> Env:
    """Build an ``Env``; ``in_intersection`` defaults to ``sl_class == 2`` (Fig. 9b).

    Fields are broadcast to one common shape (e.g. a path of ``(n,)`` classes with scalar walls).
    """
    alt = jnp.asarray(alt_class, dtype=jnp.int32)
    sl = jnp.asarray(sl_class, dtype=jnp.int32)
    inter = sl == 2 if in_intersection is None else jnp.asarray(in_intersection, dtype=bool)
    wl, wr = jnp.asarray(wall_left_m), jnp.asarray(wall_right_m)
    if not jnp.issubdtype(wl.dtype, jnp.floating):
        wl = wl.astype(float)
    if not jnp.issubdtype(wr.dtype, jnp.floating):
        wr = wr.astype(float)
    return Env(*jnp.broadcast_arrays(alt, sl, wl, wr, inter))


class Measurement(NamedTuple):
    """One sensor's measurement: ``z (m,)``, ``sigma (m,)`` (the true 1-sigma used to draw it),
    ``valid ()`` bool. Where ``valid`` is False, ``z`` and ``sigma`` are finite placeholders
    (sigma = 1) that must be masked out."""

    z: jax.Array
    sigma: jax.Array
    valid: jax.Array


class NoiseParams(NamedTuple):
    """Noise parameters of one instance as arrays (a pytree: may be traced or vmapped).

    sigma_table  (m, 3, 3)  1-sigma per measured state by [ALT-1, SL-1] (unused for vision)
    available    (3, 3)     bool, a fix exists in class [ALT-1, SL-1]
    pixel_sigma  ()         vision: sigma_OF_pixels, px/frame (0 for other sensors)
    flow_scale   ()         vision: FR * pixel_pitch / f, 1/s, so sigma = pixel_sigma*flow_scale*L
    max_range_m  ()         vision: no measurement beyond this wall distance
    """

    sigma_table: jax.Array
    available: jax.Array
    pixel_sigma: jax.Array
    flow_scale: jax.Array
    max_range_m: jax.Array


def optical_flow_sigma(
    L_m, *, pixel_sigma, frame_rate_hz, focal_length_mm, pixel_pitch_um, resolution_px
):
    """sigma_OF in m/s at wall distance ``L_m`` (Eqs. 5-6): ``W = L d / f`` with
    ``d = resolution_px * pixel_pitch``; ``sigma = pixel_sigma * FR * W / HR``."""
    d = resolution_px * pixel_pitch_um * 1e-6
    f = focal_length_mm * 1e-3
    W = L_m * d / f
    return pixel_sigma * frame_rate_hz * W / resolution_px


def _float_dtype(x) -> Any:
    dt = jnp.result_type(x)
    return dt if jnp.issubdtype(dt, jnp.floating) else jnp.result_type(float)


def _class_index(env: Env):
    a = jnp.clip(jnp.asarray(env.alt_class, jnp.int32), 1, 3) - 1
    s = jnp.clip(jnp.asarray(env.sl_class, jnp.int32), 1, 3) - 1
    return a, s


def _sigma_valid(inst: SensorInstance, env: Env, p: NoiseParams, dtype):
    """(sigma (m,), valid ()) of ``inst`` in ``env`` under parameters ``p``."""
    a, s = _class_index(env)
    available = p.available[a, s]
    if inst.vision is None:
        return p.sigma_table[:, a, s], available
    v = inst.vision
    L = jnp.asarray(env.wall_left_m if v.mount == "left" else env.wall_right_m, dtype)
    wall = jnp.isfinite(L) & (L > 0) & (L <= p.max_range_m)
    valid = available & wall
    if v.drop_in_intersection:
        valid = valid & jnp.logical_not(jnp.asarray(env.in_intersection, bool))
    L_safe = jnp.where(valid, L, jnp.ones_like(L))
    sigma = jnp.reshape(p.pixel_sigma * p.flow_scale * L_safe, (1,))
    return sigma, valid


def measure(
    inst: SensorInstance, x_true, env: Env, key, params: NoiseParams | None = None
) -> Measurement:
    """Eq. 4 for one instance: ``z = x_true[idx] + sigma * N(0, I_m)``.

    x_true (12,) true state; env: ``Env`` at the true position; key: the acquisition's PRNG key
    (``noise.acquisition_key``); params: override of ``inst.params()`` (e.g. traced for a
    sweep). ``valid`` covers the environment only (availability table, wall in range,
    intersection policy); AND it with the schedule (``measure_at`` does).
    """
    x_true = jnp.asarray(x_true)
    dtype = _float_dtype(x_true)
    p = inst.params(dtype) if params is None else params
    sigma, valid = _sigma_valid(inst, env, p, dtype)
    sigma = jnp.where(valid, sigma, jnp.ones_like(sigma)).astype(dtype)
    hx = x_true[jnp.asarray(inst.idx)].astype(dtype)
    eps = jax.random.normal(key, hx.shape, dtype)
    return Measurement(hx + sigma * eps, sigma, jnp.asarray(valid, bool))


def filter_sigma(inst: SensorInstance, env: Env, dtype=None) -> jax.Array:
    """The 1-sigma ``(m,)`` the filter assumes for ``inst`` in ``env`` (its R = diag(sigma^2)).

    Equals the true sigma unless the configuration set ``filter_noise``. Where the true
    measurement would be invalid the value is the placeholder 1.
    """
    dtype = _float_dtype(env.wall_left_m) if dtype is None else dtype
    p = inst.params(dtype, filter=True)
    sigma, valid = _sigma_valid(inst, env, p, dtype)
    return jnp.where(valid, sigma, jnp.ones_like(sigma)).astype(dtype)


def available(inst: SensorInstance, env: Env) -> jax.Array:
    """Whether the environment allows ``inst`` a measurement at the true position (bool ``()``):
    the availability table by class, and for vision a wall in range on its side."""
    dtype = _float_dtype(env.wall_left_m)
    return _sigma_valid(inst, env, inst.params(dtype), dtype)[1]


def measure_at(
    inst: SensorInstance, x_true, env: Env, run_key, k, params: NoiseParams | None = None
) -> Measurement:
    """``measure`` with the instance's own stream (``noise``) at acquisition step ``k``;
    ``valid`` also requires ``k`` to be an acquisition step of ``inst.schedule``."""
    key = _noise.acquisition_key(_noise.sensor_key(run_key, inst.name), k)
    m = measure(inst, x_true, env, key, params)
    return m._replace(valid=m.valid & _schedule.is_acquisition(inst.schedule, k))


def measure_all(
    instances: Iterable[SensorInstance], x_true, env: Env, run_key, k
) -> tuple[Measurement, ...]:
    """``measure_at`` for every instance of a suite (static loop over the static suite)."""
    return tuple(measure_at(inst, x_true, env, run_key, k) for inst in instances)
