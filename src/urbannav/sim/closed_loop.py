"""The closed loop of Fig. 5 as one jitted ``lax.scan`` over the integer clock.

Step ``k -> k+1`` (``t = k dt``), carry = (true state x_k, filter state, sensor delay lines):

1. controller on the previous estimate (Eq. 3): ``u_k = K_k (x_cmd_k - x̂_k) + u_ff_k``, saturated;
2. truth: ``x_{k+1} = RK4(x_k, u_k, dt)`` (+ optional truth process noise, Eq. 7);
3. environment at the TRUE position (ALT/SL classes, Figs. 8-9; wall distances for Eq. 5);
4. each sensor due at ``k+1`` acquires from the truth (Eq. 4) into its delay line;
5. the filter predicts with ``u_k`` and fuses the measurements that ARRIVE at ``k+1``
   (stochastic cloning of Sec. III.E for delayed sensors, in ``mode='clone'``).

The scan is nested: an outer scan over the recording grid (every ``record_every`` steps) and an
inner scan over the steps between records. The schedule predicates depend on the unbatched
counter only, so under ``vmap`` over Monte Carlo runs they stay real conditionals.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from urbannav.sim.model import Arrays, Model
from urbannav.states import PSI, XE, XN
from urbannav.states import H as H_IDX

# Domains that separate the run key's streams (sensors use their own, see sensors.noise).
_FILTER_DOMAIN = 0x5EED_F11
_INIT_DOMAIN = 0x5EED_1A1
_TRUTH_DOMAIN = 0x5EED_7A7


class Record(NamedTuple):
    """What one run records on the grid ``t = j * record_every * dt``, j = 0..n_rec.

    truth, estimate, std: (n_rec+1, 12); nees: (n_rec+1,); alt_class, sl_class: (n_rec+1,) int32;
    available: (n_rec+1, n_sensors) bool (the environment allows a fix at the true position);
    nis_sum, nis_count: (n_sensors,) sums of NIS over all fusions of each sensor.
    """

    truth: Any
    estimate: Any
    std: Any
    nees: Any
    alt_class: Any
    sl_class: Any
    available: Any
    nis_sum: Any
    nis_count: Any
    gain_error: Any = None  #: (n_steps,) Appendix B, only with ``record_gain``
    gain_norm: Any = None  #: (n_steps,)


def environment(city, x, *, max_range_m=jnp.inf):
    """Env (sensors.models.Env) at the true state ``x (12,)``: classes and wall distances."""
    from urbannav.city.classify import classify
    from urbannav.city.geometry import wall_distance
    from urbannav.sensors.models import make_env

    pos = jnp.stack([x[XN], x[XE], x[H_IDX]])
    alt, sl = classify(city, pos)
    left = wall_distance(city, pos, x[PSI], -1, max_range_m)
    right = wall_distance(city, pos, x[PSI], 1, max_range_m)
    return make_env(alt, sl, left, right)


def _covariance(model: Model, fstate):
    from urbannav.filters import ekf, enkf

    if model.filt.kind == "ekf":
        return ekf.mean_cov(fstate)
    return enkf.mean_cov(fstate)


def _nees(model: Model, fstate, x_true):
    xm, P = _covariance(model, fstate)
    e = x_true - xm
    e = e.at[PSI].set(jnp.angle(jnp.exp(1j * e[PSI])).astype(e.dtype))
    return e @ jnp.linalg.solve(P, e)


def make_run(model: Model, *, record_gain: bool = False):
    """``run(arrays, key) -> Record`` for one Monte Carlo run (pure, jit/vmap-able).

    ``record_gain`` (ENKF only): also record, per step, the Frobenius norm of the closed-form
    minus the ensemble gain of the sensors fused at that step (Appendix B)."""
    from urbannav.sensors import models as smodels
    from urbannav.sensors import noise as snoise
    from urbannav.vehicle import guidance, integrate
    from urbannav.vehicle.dynamics import derivatives

    suite = model.suite
    schedules = model.schedules
    filt = model.filt
    dt = model.dt_s
    R = model.record_every
    n_rec = model.n_steps // R
    dtype = model.dtype
    n_s = len(suite)
    nbuf = [s.delay_steps // s.period_steps + 1 for s in schedules]
    truth_noise = bool(model.scenario.vehicle.truth_process_noise)

    def acquire(i, k, x, env, skey, buf):
        """Sensor i at step k: measure if due, store in its delay line, read what arrives."""
        inst, sch = suite[i], schedules[i]
        acq = (k >= sch.phase_steps) & ((k - sch.phase_steps) % sch.period_steps == 0)

        def do(b):
            meas = smodels.measure(inst, x, env, snoise.acquisition_key(skey, k))
            j = ((k - sch.phase_steps) // sch.period_steps) % nbuf[i]
            return (
                b[0].at[j].set(meas.z.astype(dtype)),
                b[1].at[j].set(smodels.filter_sigma(inst, env, dtype)),
                b[2].at[j].set(meas.valid),
            )

        buf = lax.cond(acq, do, lambda b: b, buf)
        ka = k - sch.delay_steps
        ja = ((ka - sch.phase_steps) // sch.period_steps) % nbuf[i]
        arrived = (ka >= sch.phase_steps) & ((ka - sch.phase_steps) % sch.period_steps == 0)
        z, sig, val = buf[0][ja], buf[1][ja], buf[2][ja] & arrived
        return buf, (z, sig, val)

    def run(arrays: Arrays, key):
        params = arrays.params
        city = arrays.city
        k_init = jax.random.fold_in(key, _INIT_DOMAIN)
        k_filt = jax.random.fold_in(key, _FILTER_DOMAIN)
        k_truth = jax.random.fold_in(key, _TRUTH_DOMAIN)
        skeys = [snoise.sensor_key(key, inst.name) for inst in suite]
        x0 = arrays.x0
        fstate = filt.init(k_init, x0, arrays.P0)
        bufs = tuple(
            (
                jnp.zeros((nbuf[i], len(inst.idx)), dtype),
                jnp.ones((nbuf[i], len(inst.idx)), dtype),
                jnp.zeros((nbuf[i],), bool),
            )
            for i, inst in enumerate(suite)
        )
        q_sd = jnp.sqrt(arrays.Q_truth)

        def one_step(carry, k):
            x, fs, bufs, nis_sum, nis_cnt = carry
            x_hat = filt.mean(fs)
            u = guidance.control(arrays.x_cmd[k], arrays.u_ff[k], arrays.K[k], x_hat, params)
            x_next = integrate.rk4_step_looped(derivatives, x, u, dt, params)
            if truth_noise:  # static: no draws at all when the truth is deterministic
                w = jax.random.normal(jax.random.fold_in(k_truth, k), x.shape, dtype)
                x_next = x_next + q_sd * w
            k1 = k + 1
            env = environment(city, x_next)
            new_bufs = []
            arrivals = []
            for i in range(n_s):
                b, arr = acquire(i, k1, x_next, env, skeys[i], bufs[i])
                new_bufs.append(b)
                arrivals.append(arr)
            fs, info = filt.step(fs, u, k1, tuple(arrivals), jax.random.fold_in(k_filt, k1))
            if n_s:
                fused = jnp.isfinite(info.nis)
                nis_sum = nis_sum + jnp.where(fused, info.nis, 0.0)
                nis_cnt = nis_cnt + fused.astype(jnp.int32)
            ys = None
            if record_gain:
                ge = jnp.where(jnp.isfinite(info.gain_error), info.gain_error, 0.0)
                gn = jnp.where(jnp.isfinite(info.gain_norm), info.gain_norm, 0.0)
                ys = (jnp.sqrt(jnp.sum(ge**2)), jnp.sqrt(jnp.sum(gn**2)))
            return (x_next, fs, tuple(new_bufs), nis_sum, nis_cnt), ys

        def snapshot(x, fs):
            xm, P = _covariance(model, fs)
            env = environment(city, x)
            avail = [smodels.available(inst, env) for inst in suite]
            av = jnp.stack(avail) if avail else jnp.zeros((0,), bool)
            sd = jnp.sqrt(jnp.clip(jnp.diag(P), 0))
            return (x, xm, sd, _nees(model, fs, x), env.alt_class, env.sl_class, av)

        def block(carry, j):
            ks = j * R + jnp.arange(R)
            carry, ys = lax.scan(one_step, carry, ks)
            return carry, (snapshot(carry[0], carry[1]), ys)

        carry0 = (x0, fstate, bufs, jnp.zeros((n_s,), dtype), jnp.zeros((n_s,), jnp.int32))
        first = snapshot(x0, fstate)
        carry, (recs, ys) = lax.scan(block, carry0, jnp.arange(n_rec))
        stacked = [jnp.concatenate([f[None], r], axis=0) for f, r in zip(first, recs, strict=True)]
        gains = {}
        if record_gain:
            gains = {"gain_error": ys[0].reshape(-1), "gain_norm": ys[1].reshape(-1)}
        return Record(*stacked, nis_sum=carry[3], nis_count=carry[4], **gains)

    return run


def make_chunk_runner(model: Model, *, record_gain: bool = False):
    """``runner(arrays, keys (B, 2)) -> Record`` with a leading run axis: ``jit(vmap(run))``."""
    run = make_run(model, record_gain=record_gain)
    return jax.jit(jax.vmap(run, in_axes=(None, 0)))
