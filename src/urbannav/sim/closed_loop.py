"""The closed loop of Fig. 5 as one jitted ``lax.scan`` over the integer clock.

Step ``k -> k+1`` (``t = k dt``), carry :class:`Carry` (true state x_k, estimator state, one
delay line per sensor, NIS sums), in named stages:

1. controller on the previous estimate (Eq. 3): ``u_k = K_k (x_cmd_k - x̂_k) + u_ff_k``, saturated;
2. truth step: ``x_{k+1} = truth_step(x_k, u_k, env, key)``, RK4 of Eq. 1 (+ optional truth
   process noise, Eq. 7);
3. environment at the TRUE position (ALT/SL classes, Figs. 8-9; wall distances for Eq. 5);
4. sensors: each sensor due at ``k+1`` acquires from the truth (its measurement model) into its
   delay line (:mod:`urbannav.sensors.delay_line`); the arrivals at ``k+1`` are read out;
5. estimator: predicts with ``u_k`` and fuses the measurements that ARRIVE at ``k+1``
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

from urbannav.city.classify import classify
from urbannav.city.geometry import wall_distance
from urbannav.sensors import acquisition as smodels
from urbannav.sensors import delay_line, stage
from urbannav.sensors import noise as snoise
from urbannav.sensors.schedule import traced as traced_schedule
from urbannav.sim import streams
from urbannav.sim.setup import Arrays, Model
from urbannav.states import PSI, XE, XN
from urbannav.states import H as H_IDX
from urbannav.vehicle import dispersion, guidance, integrate
from urbannav.vehicle.dynamics import derivatives
from urbannav.vehicle.specific_force import specific_force
from urbannav.wind import field as air_field
from urbannav.wind import ground as air_ground


class Carry(NamedTuple):
    """The scan carry of one run: the true state ``x (12,)``, the estimator's state, one
    :class:`~urbannav.sensors.delay_line.DelayLine` per sensor, and per-sensor sums of NIS and
    fusion counts ``(n_sensors,)``."""

    x: Any
    fstate: Any
    lines: tuple
    nis_sum: Any
    nis_count: Any
    #: the air (urbannav.wind.field.AirState) with a ``[wind]``; None in still air
    air: Any = None
    #: (n_diag,) the sensors' diagnostics of their latest acquisitions (``Record.diag``);
    #: None without sensors that have diagnostics
    diag: Any = None
    #: (2, n_sensors) int32 with an innovation gate: measurements tested and rejected so far
    #: (``Record.gate_tested`` / ``gate_rejected``); None without a gated sensor
    gate: Any = None
    #: per sensor, the state of its error process (a drifting bias) or None; None when no
    #: sensor has one
    sstate: Any = None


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
    #: (n_steps, 4) Appendix B, only with ``record_gain``: per form of
    #: ``filters.gain_reference.FORMS`` (raw, normalised, vs EKF P, vs EKF P normalised)
    gain_error: Any = None
    gain_norm: Any = None  #: (n_steps, 4) the reference gain's norm in the same forms
    #: (n_rec+1, n_diag) the sensors' diagnostics (e.g. GNSS received/NLOS satellites and
    #: DOP; names: :func:`diagnostic_names`) of each sensor's latest acquisition at or before
    #: the record (computed with the acquisition; at t = 0: at the initial true state), None
    #: if none
    diag: Any = None
    #: (n_rec+1, 3) NED wind at the true aircraft, with a ``[wind]`` or ``filter.wind``
    wind_truth: Any = None
    #: (n_rec+1, 2) estimated (w_N, w_E) and its 1-sigma, with ``filter.wind = "estimate"``
    wind_estimate: Any = None
    wind_std: Any = None
    #: (n_rec+1, n_sensors) int32 with an innovation gate (``[sensors.NAME] gate_sigma`` or
    #: ``gate_probability``): the measurements each sensor had tested against its gate, and
    #: those the gate rejected, counted from the start to the record (an ungated sensor: its
    #: fusions, none rejected); None without a gated sensor
    gate_tested: Any = None
    gate_rejected: Any = None
    #: (n_rec+1, n_aux) the estimator's states beyond the paper's 12 and their 1-sigma (the
    #: INS's IMU bias estimates; names ``Estimator.aux_state_names``), None if it has none
    aux_estimate: Any = None
    aux_std: Any = None
    #: (n_rec+1, n_truth) the sensors' error processes at their latest acquisition (an IMU's
    #: total biases; names :func:`sensor_truth_names`), None without such a sensor
    sensor_truth: Any = None


def diagnostic_names(model: Model) -> tuple[tuple[str, str], ...]:
    """``(sensor, name)`` of each column of ``Record.diag`` (the sensors' ``DIAGNOSTICS``)."""
    return tuple((inst.name, n) for inst in model.suite for n in smodels.diagnostic_names(inst))


def sensor_truth_names(model: Model) -> tuple[tuple[str, str], ...]:
    """``(sensor, name)`` of each column of ``Record.sensor_truth`` (the stateful sensors'
    ``truth_names``)."""
    return tuple(
        (inst.name, n)
        for inst in model.suite
        if smodels.has_state(inst)
        for n in smodels.truth_names(inst)
    )


def environment(city, x, *, max_range_m=jnp.inf):
    """Env (sensors.acquisition.Env) at the true state ``x (12,)``: classes and wall distances."""
    pos = jnp.stack([x[XN], x[XE], x[H_IDX]])
    alt, sl = classify(city, pos)
    left = wall_distance(city, pos, x[PSI], -1, max_range_m)
    right = wall_distance(city, pos, x[PSI], 1, max_range_m)
    return smodels.make_env(alt, sl, left, right)


def make_truth_step(model: Model):
    """``truth_step(x (12,), u (4,), env, key) -> x_next (12,)``: the true aircraft over one step.

    ``x_{k+1} = RK4(f, x_k, u_k, dt)`` of the nonlinear model (Eq. 1), plus, with
    ``vehicle.truth_process_noise``, ``sqrt(Q_truth) * N(0, I)`` (Eq. 7's ``w``). ``env`` is the
    air the aircraft flies in (``None``: still air, the paper's case); the place where wind and
    turbulence enter the dynamics. ``key``: this step's key of the truth stream.
    """
    dt = model.dt_s
    truth_noise = bool(model.scenario.vehicle.truth_process_noise)

    def truth_step(x, u, env, key, *, params, q_sd):
        if env is None:  # still air
            x_next = integrate.rk4_step_looped(derivatives, x, u, dt, params)
        else:  # env: urbannav.wind.field.AirSample, the wind over the step
            x_next = air_field.rk4_in_air(x, u, dt, params, env)
        if truth_noise:  # static: no draws at all when the truth is deterministic
            x_next = x_next + q_sd * jax.random.normal(key, x.shape, x.dtype)
        return x_next

    return truth_step


def truth_specific_force(x, u, params, air_env=None, dt_s: float = 1.0):
    """``f_b (3,)``: the specific force an IMU at the truth's centre of gravity senses at ``x``
    (the end of the step) with the control ``u`` held over the step
    (:func:`urbannav.vehicle.specific_force.specific_force`); in the air (``air_env``, the
    :class:`urbannav.wind.field.AirSample` of the step) with the wind, its rate over the step
    and the angular gusts at the step's end, as the truth step's last RK4 stage sees them
    (``dt_s``: the step, for the wind's rate)."""
    if air_env is None:
        return specific_force(x, u, params)[0]
    dtype = x.dtype
    w1 = air_env.wind1.astype(dtype)
    wdot = (w1 - air_env.wind0.astype(dtype)) / jnp.asarray(dt_s, dtype)
    return specific_force(x, u, params, w1, wdot, air_env.pqr1.astype(dtype))[0]


def _nees(xm, P, x_true):
    """``eᵀ P⁻¹ e`` with ``e = x_true - x̂`` (heading difference wrapped to (-π, π])."""
    e = x_true - xm
    e = e.at[PSI].set(jnp.angle(jnp.exp(1j * e[PSI])).astype(e.dtype))
    return e @ jnp.linalg.solve(P, e)


def _stack(vals, dtype):
    """``(n,)`` of the diagnostic values ``vals`` (a tuple of scalars) in ``dtype``."""
    return jnp.stack([jnp.asarray(v, dtype) for v in vals])


def make_run(model: Model, *, record_gain: bool = False):
    """``run(arrays, key) -> Record`` for one Monte Carlo run (pure, jit/vmap-able).

    ``record_gain`` (ENKF only): also record, per step, the Frobenius norm of the closed-form
    minus the ensemble gain of the sensors fused at that step (Appendix B)."""
    suite = model.suite
    schedules = model.schedules
    filt = model.filt
    R = model.record_every
    n_rec = model.n_steps // R
    dtype = model.dtype
    n_s = len(suite)
    n_diag = len(diagnostic_names(model))
    n_diags = [len(smodels.diagnostic_names(inst)) for inst in suite]
    offsets = [sum(n_diags[:i]) for i in range(n_s)]
    truth_step = make_truth_step(model)
    air = model.air  # static AirConfig, or None (still air)
    n_x = int(model.arrays.P0.shape[0])  # 12, or 14 with the wind estimated
    has_wind = air is not None or n_x > 12
    has_gate = model.arrays.gates is not None  # static: some sensor has an innovation gate
    # sensors whose acquisition the filter's latest estimate aids (GNSS 3DMA), static
    aided = [smodels.uses_prior(inst) for inst in suite]
    # sensors whose errors have memory (their state in the carry), static
    stateful = [smodels.has_state(inst) for inst in suite]
    # a sensor that reads the truth's specific force (an IMU): computed once per step, static
    kinematic = any(smodels.senses_specific_force(inst) for inst in suite)
    est = filt.estimator
    n_aux = len(est.aux_state_names) if est is not None else 0  # the INS's biases, static
    # the sensors' error processes recorded beside the estimates (an IMU's biases), static
    truth_names = [smodels.truth_names(inst) if stateful[i] else () for i, inst in enumerate(suite)]
    n_truth = sum(len(t) for t in truth_names)
    # sensors measuring a ground-relative speed (GPS speed, optical flow): in wind, the truth
    # measures |v_g| (urbannav.wind.ground); in still air the plain model, unchanged
    ground = [
        air_ground.ground_model(inst, inst.meas_model())
        if air is not None and any(air_ground.flags(inst))
        else None
        for inst in suite
    ]

    def run(arrays: Arrays, key):
        params = arrays.params
        city = arrays.city
        # the run's streams by domain (urbannav.sim.streams); the air has its own
        k_init, k_filt, k_truth, k_air = streams.run_streams(key)
        skeys = [snoise.sensor_key(key, inst.name) for inst in suite]
        # the schedules as traced values (one program for a study over rates and delays)
        traced_schedules = tuple(traced_schedule(arrays.schedules[i]) for i in range(n_s))
        x0 = arrays.x0
        q_sd = jnp.sqrt(arrays.Q_truth)
        # the true aircraft: nominal, or this run's draw with [vehicle.dispersion] (static);
        # the controller and the filter keep the nominal parameters
        params_true, thrust_factor = params, None
        if arrays.dispersion is not None:
            k_disp = jax.random.fold_in(key, streams.DISPERSION_DOMAIN)
            params_true, x0, thrust_factor = dispersion.draw(params, x0, arrays.dispersion, k_disp)

        def one_step(c: Carry, k_eta) -> tuple[Carry, Any]:
            k, eta = k_eta  # eta: this step's Dryden noise (None without turbulence)
            # 1. controller on the previous estimate (Eq. 3)
            x_hat = filt.mean(c.fstate)
            if n_x > 12:  # static: the wind states are not fed back (Eq. 3 on the 12 states)
                x_hat = x_hat[:12]
            u = guidance.control(arrays.x_cmd[k], arrays.u_ff[k], arrays.K[k], x_hat, params)
            # 2. truth step (in the air: the wind over the step, urbannav.wind.field)
            air_c, air_env = c.air, None
            if air is not None:
                air_c, air_env = air_field.advance_air(
                    air, arrays.air, c.air, c.x, k, model.dt_s, eta
                )
            u_true = u if thrust_factor is None else u.at[3].multiply(thrust_factor)
            x_next = truth_step(
                c.x, u_true, air_env, streams.step_key(k_truth, k), params=params_true, q_sd=q_sd
            )
            k1 = k + 1
            # 3. environment at the true position (with an IMU: the truth's specific force at
            # t_{k+1} under the control held over the step, urbannav.vehicle.specific_force)
            env = environment(city, x_next)
            if kinematic:  # static
                env = env._replace(
                    specific_force_b=truth_specific_force(
                        x_next, u_true, params_true, air_env, model.dt_s
                    )
                )
            x_sense = x_next
            if air is not None:
                air_c = air_field.observe(air, arrays.air, air_c, env.alt_class, env.sl_class)
                x_sense = jnp.concatenate([x_next, air_c.wind])
            # 4. sensors: acquisitions into the delay lines, arrivals out
            lines, arrivals, diags = [], [], []
            sstates = list(c.sstate) if c.sstate is not None else None
            for i in range(n_s):
                dg = None if not n_diags[i] else c.diag[offsets[i] : offsets[i] + n_diags[i]]
                npar, fpar = arrays.noise[i]  # true and filter noise parameters (traced)
                extra = {}
                if stateful[i]:  # static: the state and the (traced) period between acquisitions
                    period_s = traced_schedules[i].period_steps * jnp.asarray(model.dt_s, dtype)
                    extra = {"state": sstates[i], "period_s": period_s}
                res = stage.sense(
                    suite[i],
                    traced_schedules[i],
                    c.lines[i],
                    k1,
                    skeys[i],
                    x_sense,
                    env,
                    dtype,
                    npar,
                    fpar,
                    truth_model=ground[i],
                    in_air=air is not None,
                    diag=dg,
                    prior=(lambda fs=c.fstate: filt.mean_cov(fs)) if aided[i] else None,
                    **extra,
                )
                line, arr, dg = res[:3]
                if stateful[i]:
                    sstates[i] = res[3]
                lines.append(line)
                arrivals.append(arr)
                if dg is not None:
                    diags.append(dg)
            diag = jnp.concatenate(diags) if diags else None
            # 5. estimator: predict with u, fuse the arrivals
            fs, info = filt.step(
                c.fstate,
                u,
                k1,
                tuple(arrivals),
                streams.step_key(k_filt, k1),
                schedules=traced_schedules,
                key_index=arrays.sensor_keys,
                gates=arrays.gates,
                input_params=tuple(fp.options for _, fp in arrays.noise),
            )
            nis_sum, nis_cnt, gate = c.nis_sum, c.nis_count, c.gate
            if n_s:
                fused = jnp.isfinite(info.nis)  # tested, where a sensor has a gate
                nis_sum = nis_sum + jnp.where(fused, info.nis, 0.0)
                nis_cnt = nis_cnt + fused.astype(jnp.int32)
            if has_gate:  # static
                gate = gate + jnp.stack([fused, info.rejected]).astype(jnp.int32)
            ys = None
            if record_gain:
                ge = jnp.where(jnp.isfinite(info.gain_error), info.gain_error, 0.0)
                gn = jnp.where(jnp.isfinite(info.gain_norm), info.gain_norm, 0.0)
                # stacked over the sensors fused in this step, per form (gain_reference.FORMS)
                ys = (jnp.sqrt(jnp.sum(ge**2, axis=0)), jnp.sqrt(jnp.sum(gn**2, axis=0)))
            sst = tuple(sstates) if sstates is not None else None
            c = Carry(
                x_next,
                fs,
                tuple(lines),
                nis_sum,
                nis_cnt,
                air=air_c,
                diag=diag,
                gate=gate,
                sstate=sst,
            )
            return c, ys

        def snapshot(x, fs, k, air_s=None, diag=None, gate=None, sst=None):
            xm, P = filt.mean_cov(fs)
            env = environment(city, x)
            avail = [
                smodels.available(inst, env, arrays.noise[i][0]) for i, inst in enumerate(suite)
            ]
            av = jnp.stack(avail) if avail else jnp.zeros((0,), bool)
            sd = jnp.sqrt(jnp.clip(jnp.diag(P), 0))
            wind = jnp.zeros((3,), dtype) if air_s is None else air_s.wind
            x_t = jnp.concatenate([x, wind[:2]]) if n_x > 12 else x  # NEES of the augmented state
            out = (x, xm[:12], sd[:12], _nees(xm, P, x_t), env.alt_class, env.sl_class, av)
            if n_diag:  # static: the latest acquisitions' diagnostics (GNSS), from the carry
                out = out + (diag,)
            if has_wind:  # static: the wind at the truth (and its estimate)
                out = out + (wind,)
                if n_x > 12:
                    out = out + (xm[12:14], sd[12:14])
            if has_gate:  # static: the gate's counts so far (tested, rejected)
                out = out + (gate[0], gate[1])
            if n_aux:  # static: the estimator's own states (the INS's IMU biases) and sigmas
                out = out + tuple(est.aux_mean_std(fs))
            if n_truth:  # static: the sensors' error processes at the latest acquisition
                out = out + (
                    jnp.concatenate(
                        [
                            jnp.asarray(smodels.truth_values(inst, sst[i]), dtype)
                            for i, inst in enumerate(suite)
                            if truth_names[i]
                        ]
                    ),
                )
            return out

        def block(c: Carry, j):
            ks = j * R + jnp.arange(R)
            # the air's own stream, one draw per block (urbannav.wind.field.block_noise)
            eta = None
            if air is not None:
                eta = air_field.block_noise(air, streams.step_key(k_air, j), R, dtype)
            c, ys = lax.scan(one_step, c, (ks, eta))
            snap = snapshot(c.x, c.fstate, (j + 1) * R, c.air, c.diag, c.gate, c.sstate)
            return c, (snap, ys)

        air0 = None
        x0_filter = x0
        if air is not None:
            env0 = environment(city, x0)
            target0 = air_field.shelter_target_at(air, arrays.air, env0.alt_class, env0.sl_class)
            air0 = air_field.init_air(
                air, arrays.air, x0, target0, jax.random.fold_in(key, air_field.AIR_INIT_DOMAIN)
            )
        if n_x > 12:  # the filter's prior about the true initial wind (Table 8's convention)
            w0 = jnp.zeros((2,), dtype) if air0 is None else air0.wind[:2]
            x0_filter = jnp.concatenate([x0, w0])
        fstate = filt.init(k_init, x0_filter, arrays.P0)
        diag0 = None  # the diagnostics at the initial true state, until the first acquisition
        if n_diag:
            env0 = environment(city, x0)
            diag0 = _stack(
                [
                    v
                    for i, inst in enumerate(suite)
                    for v in smodels.diagnostics(inst, x0, env0, 0, dtype, arrays.noise[i][0])
                ],
                dtype,
            )
        carry0 = Carry(
            x=x0,
            fstate=fstate,
            lines=tuple(
                delay_line.empty(
                    sch, inst.m, dtype, smodels.aux_template(inst, dtype), ring=cap.ring
                )
                for inst, sch, cap in zip(suite, schedules, model.capacity, strict=True)
            ),
            nis_sum=jnp.zeros((n_s,), dtype),
            nis_count=jnp.zeros((n_s,), jnp.int32),
            air=air0,
            diag=diag0,
            gate=jnp.zeros((2, n_s), jnp.int32) if has_gate else None,
            sstate=(
                tuple(
                    smodels.init_state(inst, snoise.state_key(skeys[i]), dtype, arrays.noise[i][0])
                    if stateful[i]
                    else None
                    for i, inst in enumerate(suite)
                )
                if any(stateful)
                else None
            ),
        )
        first = snapshot(x0, fstate, 0, air0, diag0, carry0.gate, carry0.sstate)
        carry, (recs, ys) = lax.scan(block, carry0, jnp.arange(n_rec))
        stacked = [jnp.concatenate([f[None], r], axis=0) for f, r in zip(first, recs, strict=True)]
        gains = {}
        if record_gain:
            gains = {  # (n_steps, n_forms)
                "gain_error": ys[0].reshape((-1, *ys[0].shape[2:])),
                "gain_norm": ys[1].reshape((-1, *ys[1].shape[2:])),
            }
        if n_truth:  # static: popped from the end first
            gains["sensor_truth"] = stacked.pop()
        if n_aux:
            gains["aux_std"] = stacked.pop()
            gains["aux_estimate"] = stacked.pop()
        if has_gate:  # static: popped from the end
            gains["gate_rejected"] = stacked.pop()
            gains["gate_tested"] = stacked.pop()
        if has_wind:  # static: popped from the end, before the diagnostics
            if n_x > 12:
                gains["wind_std"] = stacked.pop()
                gains["wind_estimate"] = stacked.pop()
            gains["wind_truth"] = stacked.pop()
        if n_diag:
            gains["diag"] = stacked.pop()
        return Record(*stacked, nis_sum=carry.nis_sum, nis_count=carry.nis_count, **gains)

    return run


def make_chunk_runner(model: Model, *, record_gain: bool = False):
    """``runner(arrays, keys (B, 2)) -> Record`` with a leading run axis: ``jit(vmap(run))``."""
    run = make_run(model, record_gain=record_gain)
    return jax.jit(jax.vmap(run, in_axes=(None, 0)))
