"""Measurements at the true state: z = h(x) + v, v ~ N(0, diag(sigma^2))  (Eq. 4).

``h``, the sigma and the availability are the instance's measurement model's
(:mod:`urbannav.sensors.types`): the paper's linear selections with noise by ALT/SL class
(Tables 4-6), the optical flow of Eqs. 5-6, ranges to beacons; a model with an acquisition of
its own (GNSS, LTE OTDOA) through :func:`acquire`.

Everything here is a pure function, jit/vmap-able; the sensor instance is static (closed over
or a static argument) and its noise parameters are turned into arrays of ``x_true``'s dtype.
Availability is a mask: no Python branching on traced values.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.sensors import noise as _noise
from urbannav.sensors import schedule as _schedule
from urbannav.sensors import types as _types
from urbannav.sensors.noise_params import NoiseParams, noise_params


class Env(NamedTuple):
    """The environment at the TRUE position (computed by the engine from the city).

    All fields are scalars per run (any batch shape works under ``vmap``).
    """

    alt_class: Any  #: int32 in 1..3 (Fig. 8): 1 above the tallest building, 3 below the shortest
    sl_class: Any  #: int32 in 1..3 (Fig. 9): 1 canyon, 2 intersection, 3 one-sided street
    wall_left_m: Any  #: float, perpendicular distance to the wall on the left; inf if none
    wall_right_m: Any  #: float, distance to the wall on the right; inf if none
    in_intersection: Any  #: bool
    #: (3,) the truth's specific force in body axes (m/s^2), for a suite with a model that
    #: senses it (``SensorModel.senses_specific_force``: an IMU); None otherwise
    specific_force_b: Any = None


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


def _float_dtype(x) -> Any:
    dt = jnp.result_type(x)
    return dt if jnp.issubdtype(dt, jnp.floating) else jnp.result_type(float)


def measure(
    inst, x_true, env: Env, key, params: NoiseParams | None = None, model=None, state=None
) -> Measurement:
    """Eq. 4 for one instance: ``z = x_true[idx] + sigma * N(0, I_m)``.

    x_true (12,) true state; env: ``Env`` at the true position; key: the acquisition's PRNG key
    (``noise.acquisition_key``); params: override of ``noise_params(inst)`` (e.g. traced for a
    sweep). ``valid`` covers the environment only (availability table, wall in range,
    intersection policy); AND it with the schedule (``measure_at`` does). ``model``: a
    measurement model to use instead of the instance's (the ground-relative speed in wind,
    urbannav.wind.ground). ``state``: the error process's state at this acquisition, for a
    model with one (:meth:`SensorModel.init_state`): ``z = h(x) + e(state) + sigma N(0, I)``.
    """
    x_true = jnp.asarray(x_true)
    dtype = _float_dtype(x_true)
    p = noise_params(inst, dtype) if params is None else params
    sigma, valid = _types.model(inst.model).sigma_valid(inst, env, p, dtype)
    sigma = jnp.where(valid, sigma, jnp.ones_like(sigma)).astype(dtype)
    hx = (inst.meas_model() if model is None else model).predict(x_true).astype(dtype)
    eps = jax.random.normal(key, hx.shape, dtype)
    z = hx + sigma * eps
    if state is not None:  # static: a drifting error (its own stream, the draw above unchanged)
        m = _types.model(inst.model)
        z = z + m.state_error(inst, state, x_true, env, dtype, p).astype(dtype)
    return Measurement(z, sigma, jnp.asarray(valid, bool))


def filter_sigma(inst, env: Env, dtype=None, params: NoiseParams | None = None) -> jax.Array:
    """The 1-sigma ``(m,)`` the filter assumes for ``inst`` in ``env`` (its R = diag(sigma^2)).

    Equals the true sigma unless the configuration set ``filter_noise``. Where the true
    measurement would be invalid the value is the placeholder 1. ``params``: the filter's
    noise parameters as (traced) arrays, default ``noise_params(inst, dtype, filter=True)``.
    """
    dtype = _float_dtype(env.wall_left_m) if dtype is None else dtype
    p = noise_params(inst, dtype, filter=True) if params is None else params
    sigma, valid = _types.model(inst.model).sigma_valid(inst, env, p, dtype)
    return jnp.where(valid, sigma, jnp.ones_like(sigma)).astype(dtype)


def available(inst, env: Env, params: NoiseParams | None = None) -> jax.Array:
    """Whether the environment allows ``inst`` a measurement at the true position (bool ``()``):
    its model's availability (the class table, and e.g. a camera's wall in range)."""
    dtype = _float_dtype(env.wall_left_m)
    p = noise_params(inst, dtype) if params is None else params
    return _types.model(inst.model).sigma_valid(inst, env, p, dtype)[1]


def _own_params(inst, dtype, params, filter_params):
    """The true and filter :class:`NoiseParams` for a model's own hooks (default the
    instance's own, as arrays of ``dtype``)."""
    if params is None:
        params = noise_params(inst, dtype)
    if filter_params is None:
        filter_params = noise_params(inst, dtype, filter=True)
    return params, filter_params


def acquire(inst, x_true, env: Env, key, k, dtype, params=None, filter_params=None, prior=None):
    """What sensor ``inst`` stores in its delay line at acquisition step ``k`` (the engine's
    stage 4): ``(z (m,), filter_sigma (m,), valid (), aux)``.

    A model with its own acquisition (:meth:`SensorModel.has_own_acquisition` true for
    ``inst``; its :meth:`SensorModel.measure`, e.g. GNSS: pseudoranges with a clock bias, NLOS
    excess, the receiver's fix; ``params``: the traced :class:`NoiseParams`, whose
    ``available`` table and ``options`` it honours) returns these itself, ``aux`` being a
    pytree the filter's ``h(x, aux)`` needs (it travels with the measurement through the delay
    line); ``measure`` may return ``None`` for the standard path. Every other model: Eq. 4 by
    :func:`measure` (``z = h(x_true) + sigma N(0, I)``), the filter's sigma by
    :func:`filter_sigma`, and ``aux = ()``; ``params`` / ``filter_params``: the true and the
    filter's :class:`NoiseParams` as (traced) engine inputs (default the instance's own), so a
    study over noise levels and availability shares one program. ``prior``: the filter's
    latest ``(mean, cov)`` for a model that :meth:`~SensorModel.uses_prior`."""
    model = _types.model(inst.model)
    if model.has_own_acquisition(inst):
        params, filter_params = _own_params(inst, dtype, params, filter_params)
        kw = {"prior": prior} if prior is not None else {}
        out = model.measure(inst, x_true, env, key, k, dtype, params, filter_params, **kw)
        if out is not None:
            return out
    meas = measure(inst, x_true, env, key, params)
    return meas.z, filter_sigma(inst, env, dtype, filter_params), meas.valid, ()


def has_state(inst) -> bool:
    """Whether ``inst``'s errors have memory (static: its model's
    :meth:`~SensorModel.init_state` is not None; checked on a zero key)."""
    m = _types.model(inst.model)
    probe = jax.eval_shape(
        lambda: m.init_state(inst, jax.random.PRNGKey(0), jnp.float32, noise_params(inst))
    )
    return probe is not None


def init_state(inst, key, dtype, params=None):
    """The error process's state at the start of a run (``None`` without one); ``key``: the
    sensor's state key (:func:`urbannav.sensors.noise.state_key`)."""
    params = noise_params(inst, dtype) if params is None else params
    return _types.model(inst.model).init_state(inst, key, dtype, params)


def acquire_with_state(
    inst, x_true, env: Env, key, state_step_key, period_s, dtype, state, params, filter_params
):
    """:func:`acquire` for a sensor whose errors have memory: the state advanced over the
    ``period_s`` since the previous acquisition (:meth:`SensorModel.advance_state`, with
    ``state_step_key``), then Eq. 4 plus its error, ``z = h(x) + e(state) + sigma N(0, I)``.
    Returns ``((z, filter_sigma, valid, ()), state)``. A model with a stateful acquisition of
    its own (:meth:`SensorModel.acquire_with_state` not None, an IMU) returns these itself."""
    model = _types.model(inst.model)
    own = model.acquire_with_state(
        inst, x_true, env, key, state_step_key, period_s, dtype, state, params, filter_params
    )
    if own is not None:
        return own
    state = model.advance_state(inst, state, state_step_key, period_s, dtype, params)
    meas = measure(inst, x_true, env, key, params, state=state)
    return (meas.z, filter_sigma(inst, env, dtype, filter_params), meas.valid, ()), state


def never_available(inst) -> bool:
    """Whether ``inst`` can never deliver a measurement: its availability table (Tables 5-6 by
    ALT/SL class) is false in every class (every model honours it, those with their own
    acquisition too: the traced ``NoiseParams.available``). Such a sensor takes its analysis
    key behind the others (:func:`urbannav.sim.streams.analysis_key_index`), so that it changes
    no other draw."""
    table = getattr(inst, "availability", None)
    if table is None:
        return False
    return not bool(np.any(np.asarray(table, dtype=bool)))


def truth_names(inst) -> tuple[str, ...]:
    """Names of the values of a stateful sensor's error process recorded beside the estimates
    (:meth:`SensorModel.truth_names`; an IMU's biases), ``()`` for the others."""
    return tuple(_types.model(inst.model).truth_names(inst))


def truth_values(inst, state):
    """``(n,)`` the values of :func:`truth_names` of the error process ``state``."""
    return _types.model(inst.model).truth_values(inst, state)


def senses_specific_force(inst) -> bool:
    """Whether ``inst``'s acquisition reads ``Env.specific_force_b`` (static; its model's
    :attr:`~SensorModel.senses_specific_force`: an IMU)."""
    return bool(_types.model(inst.model).senses_specific_force)


def process_input(inst) -> bool:
    """Whether ``inst``'s samples are a process input (static; its model's
    :attr:`~SensorModel.process_input`: an IMU)."""
    return bool(_types.model(inst.model).process_input)


def uses_prior(inst) -> bool:
    """Whether ``inst``'s acquisition is aided by the filter's latest estimate (static:
    :meth:`SensorModel.uses_prior`)."""
    return bool(_types.model(inst.model).uses_prior(inst))


def own_acquisition(inst) -> bool:
    """Whether ``inst`` acquires through its model's own :meth:`SensorModel.measure` (which may
    read its static tables) rather than :func:`measure` with the traced :class:`NoiseParams`
    (a static, set-up choice: :meth:`SensorModel.has_own_acquisition`)."""
    return bool(_types.model(inst.model).has_own_acquisition(inst))


def aux_template(inst, dtype) -> Any:
    """Shapes and dtypes (``jax.ShapeDtypeStruct`` pytree) of one acquisition's ``aux`` of
    ``inst`` (``()`` for models without their own acquisition)."""
    if not own_acquisition(inst):
        return ()
    x = jnp.zeros((12,), dtype)
    env = make_env(1, 1, jnp.asarray(jnp.inf, dtype), jnp.asarray(jnp.inf, dtype))
    prior = (x, jnp.eye(12, dtype=dtype)) if uses_prior(inst) else None  # shapes only
    key = jax.random.PRNGKey(0)
    out = jax.eval_shape(lambda: acquire(inst, x, env, key, jnp.int32(0), dtype, prior=prior))
    return out[3]


def diagnostic_names(inst) -> tuple[str, ...]:
    """Names of the per-step diagnostics of ``inst`` (its model's
    :meth:`SensorModel.diagnostic_names`, e.g. GNSS: received and NLOS satellites, DOP),
    recorded on the grid."""
    return tuple(_types.model(inst.model).diagnostic_names(inst))


def diagnostics(inst, x_true, env: Env, k, dtype, params=None) -> tuple:
    """Values ``()`` of :func:`diagnostic_names` at the true state at step ``k`` (the model's
    :meth:`SensorModel.diagnostics`; ``params``: the traced true :class:`NoiseParams`, default
    the instance's); ``()`` when it has none."""
    if not diagnostic_names(inst):
        return ()
    params = noise_params(inst, dtype) if params is None else params
    return tuple(_types.model(inst.model).diagnostics(inst, x_true, env, k, dtype, params))


def acquire_diagnostics(
    inst, x_true, env: Env, key, k, dtype, params=None, filter_params=None, prior=None
):
    """:func:`acquire` and :func:`diagnostics` of one acquisition at step ``k``: ``((z, filter
    sigma, valid, aux), diagnostics tuple)``. A model with its own acquisition may compute both
    from one evaluation of its geometry (:meth:`SensorModel.measure_diagnostics`; GNSS: one
    visibility evaluation instead of two; the measurement is the one :func:`acquire` gives);
    ``None`` means separately."""
    model = _types.model(inst.model)
    if model.has_own_acquisition(inst):
        params, filter_params = _own_params(inst, dtype, params, filter_params)
        kw = {"prior": prior} if prior is not None else {}
        out = model.measure_diagnostics(
            inst, x_true, env, key, k, dtype, params, filter_params, **kw
        )
        if out is not None:
            return out[0], tuple(out[1])
    acq = acquire(inst, x_true, env, key, k, dtype, params, filter_params, prior)
    return acq, diagnostics(inst, x_true, env, k, dtype, params)


def measure_at(
    inst, x_true, env: Env, run_key, k, params: NoiseParams | None = None
) -> Measurement:
    """``measure`` with the instance's own stream (``noise``) at acquisition step ``k``;
    ``valid`` also requires ``k`` to be an acquisition step of ``inst.schedule``."""
    key = _noise.acquisition_key(_noise.sensor_key(run_key, inst.name), k)
    m = measure(inst, x_true, env, key, params)
    return m._replace(valid=m.valid & _schedule.is_acquisition(inst.schedule, k))


def measure_all(instances: Iterable, x_true, env: Env, run_key, k) -> tuple[Measurement, ...]:
    """``measure_at`` for every instance of a suite (static loop over the static suite)."""
    return tuple(measure_at(inst, x_true, env, run_key, k) for inst in instances)
