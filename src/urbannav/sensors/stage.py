"""The engine's sensor stage (stage 4 of :mod:`urbannav.sim.closed_loop`) for one sensor.

At step ``k`` a sensor with schedule ``(T, φ, d)`` (:mod:`urbannav.sensors.schedule`)

1. acquires from the truth when ``k`` is an acquisition step (``lax.cond``: the measurement is
   only evaluated then): ``(z (m,), filter_sigma (m,), valid (), aux)`` by its measurement
   model (:func:`urbannav.sensors.acquisition.acquire`: Eq. 4, ``z = h(x_true) + sigma
   N(0, I)``, or the model's own acquisition), stored in the entry ``slot_of(k, n)`` of its
   delay line (:class:`~urbannav.sensors.delay_line.DelayLine`, ``n`` entries);
2. reads what arrives at ``k``: the entry of ``k - d``, valid when an acquisition arrives
   (:class:`~urbannav.sensors.delay_line.Arrival`).

Within a step the acquisition is stored before the arrival is read (so a sensor without delay
delivers at the step it acquires). A sensor with diagnostics (GNSS: received and NLOS
satellites, DOP) also returns those of its latest acquisition, kept between acquisitions.
Pure and jit/vmap-able; the instance, the truth model and the flags are static.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax import lax

from urbannav.sensors import acquisition
from urbannav.sensors.delay_line import Arrival, DelayLine
from urbannav.sensors.noise import acquisition_key, state_key
from urbannav.sensors.schedule import Schedule, is_acquisition, is_arrival, slot_of


def _store(line: DelayLine, j, out) -> DelayLine:
    """``line`` with entry ``j`` set to the acquisition ``out = (z, sigma, valid[, aux])``."""
    z, sigma, valid, *rest = out
    aux = rest[0] if rest else ()
    return DelayLine(
        line.z.at[j].set(z.astype(line.z.dtype)),
        line.sigma.at[j].set(sigma.astype(line.sigma.dtype)),
        line.valid.at[j].set(valid),
        jax.tree_util.tree_map(lambda r, a: r.at[j].set(a.astype(r.dtype)), line.aux, aux),
    )


def sense(
    inst,
    schedule: Schedule,
    line: DelayLine,
    k,
    sensor_key,
    x,
    env,
    dtype,
    params,
    filter_params,
    *,
    truth_model=None,
    in_air: bool = False,
    diag: Any = None,
    prior=None,
    state: Any = None,
    period_s=None,
) -> tuple[DelayLine, Arrival, Any] | tuple[DelayLine, Arrival, Any, Any]:
    """One sensor's stage at step ``k``: ``(line, arrival, diag)`` (module docstring).

    ``inst``: the static :class:`~urbannav.sensors.suite.SensorInstance`; ``schedule``: its
    schedule (static or traced values); ``sensor_key``: its stream
    (:func:`urbannav.sensors.noise.sensor_key`; the acquisition's key is
    ``acquisition_key(sensor_key, k)``); ``x``: the true state ``(12,)``, or ``[x (12,),
    wind_ned (3,)]`` when ``in_air``; ``env``: the
    :class:`~urbannav.sensors.acquisition.Env` at the true position; ``params`` /
    ``filter_params``: the true and the filter's
    :class:`~urbannav.sensors.noise_params.NoiseParams` (traced engine inputs).
    ``truth_model``: a measurement model the truth measures with instead of the instance's
    (the ground-relative speeds in wind, :mod:`urbannav.wind.ground`; it takes the whole
    ``x``; a model with its own acquisition is given the whole ``x`` instead); ``diag``:
    ``(n_diag,)`` the diagnostics of the latest acquisition for a sensor that has them,
    ``None`` otherwise; ``prior``: for a sensor whose acquisition the filter aids
    (:func:`urbannav.sensors.acquisition.uses_prior`), a function returning the filter's latest
    ``(mean, cov)``, evaluated only when the sensor acquires; ``state``: for a sensor whose
    errors have memory (:func:`urbannav.sensors.acquisition.has_state`), its error process's
    state, advanced at each acquisition over ``period_s`` (traced: the sensor's period) and
    returned as a fourth value."""
    n = line.valid.shape[0]
    due = is_acquisition(schedule, k)
    x_true = x[:12] if in_air else x
    # a model with its own acquisition and ground-relative components (GNSS Doppler velocity)
    # measures in the wind itself: it is given the whole [x, wind] (static)
    own_wind = truth_model is not None and acquisition.own_acquisition(inst)
    eq4_truth = truth_model is not None and not own_wind
    x_acq = x if own_wind else x_true

    def acquire():  # (z, filter sigma, valid, aux): Eq. 4 or the model's own
        key = acquisition_key(sensor_key, k)
        if eq4_truth:  # static
            m = acquisition.measure(inst, x, env, key, params, model=truth_model)
            return m.z, acquisition.filter_sigma(inst, env, dtype, filter_params), m.valid, ()
        pr = None if prior is None else prior()
        return acquisition.acquire(inst, x_acq, env, key, k, dtype, params, filter_params, pr)

    j_acq = slot_of(schedule, k, n)
    if state is not None:  # static: a drifting error (no diagnostics, Eq. 4's acquisition)

        def with_state(c):
            key = acquisition_key(sensor_key, k)
            k_state = acquisition_key(state_key(sensor_key), k)
            out, st = acquisition.acquire_with_state(
                inst, x_true, env, key, k_state, period_s, dtype, c[1], params, filter_params
            )
            return _store(c[0], j_acq, out), st

        line, state = lax.cond(due, with_state, lambda c: c, (line, state))
        return (*_arrival(line, schedule, k, n), diag, state)
    if diag is None:  # static: no diagnostics
        line = lax.cond(due, lambda b: _store(b, j_acq, acquire()), lambda b: b, line)
    else:

        def with_diagnostics(c):  # the acquisition and its diagnostics from one evaluation
            if eq4_truth:  # static
                out = acquire()
                vals = acquisition.diagnostics(inst, x_true, env, k, dtype, params)
            else:
                key = acquisition_key(sensor_key, k)
                pr = None if prior is None else prior()
                out, vals = acquisition.acquire_diagnostics(
                    inst, x_acq, env, key, k, dtype, params, filter_params, pr
                )
            return _store(c[0], j_acq, out), jnp.stack([jnp.asarray(v, dtype) for v in vals])

        line, diag = lax.cond(due, with_diagnostics, lambda c: c, (line, diag))
    return (*_arrival(line, schedule, k, n), diag)


def _arrival(line: DelayLine, schedule: Schedule, k, n: int) -> tuple[DelayLine, Arrival]:
    """``(line, what arrives at k)``: the entry of ``k - d``, valid when an acquisition
    arrives."""
    j = slot_of(schedule, jnp.asarray(k) - schedule.delay_steps, n)
    aux = jax.tree_util.tree_map(lambda a: a[j], line.aux)
    return line, Arrival(line.z[j], line.sigma[j], line.valid[j] & is_arrival(schedule, k), aux)
