"""The filter step the engine calls every time step: predict, then fuse the sensors' arrivals.

``make_filter(kind, *, step_fn, Q, sensors, ...)`` builds the estimator ``kind`` from the
registry (:mod:`urbannav.filters.registry`), closes over the static sensor schedules and
returns a :class:`Filter` with ``init(key, x0, P0)``, ``step(fstate, u, k, arrivals, key)``,
``mean(fstate)`` and ``mean_cov(fstate)``. It calls only the estimator interface
(:mod:`urbannav.filters.interface`), never asks which estimator it has. Order within step ``k``:

1. predict (EKF, Eqs. 8-9; ENKF forecast, Eq. 13; UKF unscented transform);
2. for each sensor, in the given order: fuse the measurement that arrives at ``k`` (if the
   schedule says one arrives), then, in ``mode="clone"``, clone the current state into the
   sensor's slot if it acquires at ``k`` (so one slot suffices when delay == period).

Modes (static): ``"clone"`` fuses a delayed measurement against the clone taken at its
acquisition (stochastic cloning, Sec. III.E); ``"acquisition"`` is the paper's "no delay"
columns: the sensors come with ``delay_steps = 0`` (``schedule.without_delay``, done once by the
model builder) and each measurement is fused at its acquisition; ``"naive"`` fuses a delayed
measurement against the current state at its arrival.

The schedule predicates are :mod:`urbannav.sensors.schedule`'s (the same code the engine's delay
lines use); they depend on the unbatched scan counter ``k`` only and gate ``lax.cond``, so under
``vmap`` over runs sensors that are not due cost nothing. The per-run ``valid`` flag of each
arrival is a mask.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from urbannav.errors import InputError
from urbannav.filters import registry
from urbannav.filters.gain_reference import FORMS, with_ekf_reference
from urbannav.filters.interface import Estimator, ProcessInput
from urbannav.measurement import MeasModel
from urbannav.sensors import schedule as sched

MODES = ("clone", "acquisition", "naive")


class FusedSensor(NamedTuple):
    """Static description of one sensor as the filter sees it.

    ``idx``: the state indices the measurement depends on (for a linear sensor, Eq. 4's ``H``
    rows select them); ``period_steps`` ≥ 1; ``phase_steps`` ≥ 0: first acquisition step;
    ``delay_steps`` ≥ 0: arrival − acquisition; ``model``: the measurement model (default: the
    linear selection of ``idx``).
    """

    name: str
    idx: tuple[int, ...]
    period_steps: int
    phase_steps: int = 0
    delay_steps: int = 0
    model: MeasModel | None = None
    #: clone slots when padded beyond ``max_in_flight`` (a study's shared program; see
    #: :class:`urbannav.sensors.schedule.Capacity`); None: as the schedule needs
    slots: int | None = None
    #: static: the sensor has an innovation gate (its NIS threshold is the traced
    #: ``gates[i]`` of :meth:`Filter.step`)
    gated: bool = False
    #: static: the sensor's samples are a process input (an IMU): an estimator with
    #: ``process_input`` takes them in ``predict``; no estimator fuses them
    process_input: bool = False

    @property
    def schedule(self) -> sched.Schedule:
        return sched.Schedule(self.period_steps, self.phase_steps, self.delay_steps)

    @property
    def meas_model(self) -> MeasModel:
        return self.model if self.model is not None else MeasModel(idx=tuple(self.idx))


class FilterInfo(NamedTuple):
    """Per-step output: ``mean (nx,)``, ``std (nx,)`` of the current state after the step, and
    ``nis (n_sensors,)`` (NaN for sensors with nothing fused at this step; a measurement the
    gate rejected keeps its NIS: the NIS of every tested measurement)."""

    mean: jnp.ndarray
    std: jnp.ndarray
    nis: jnp.ndarray
    #: with ``record_gain`` (ENKF): ``||K_closed-form - K_ensemble||_F`` and ``||K_closed-form||_F``
    #: per sensor fused at this step (NaN otherwise), Appendix B, ``(n_sensors, 4)`` in the
    #: forms of ``filters.gain_reference.FORMS`` (raw first); else None.
    gain_error: jnp.ndarray | None = None
    gain_norm: jnp.ndarray | None = None
    #: with a gated sensor: ``(n_sensors,)`` bool, the gate rejected this step's measurement
    #: (False for an ungated sensor or nothing arriving); else None
    rejected: jnp.ndarray | None = None


class Filter(NamedTuple):
    """Functions returned by :func:`make_filter` plus the static slot layout."""

    init: Callable[..., Any]
    step: Callable[..., Any]
    mean: Callable[..., Any]
    n_slots: int
    slot_offsets: tuple[int, ...]
    kind: str
    mode: str
    mean_cov: Callable[..., Any] | None = None
    estimator: Estimator | None = None
    options: Any = None  #: the estimator's Options (hashable)


def _check(sensors, mode, nx):
    if mode not in MODES:
        raise InputError(f"filter mode must be one of {', '.join(MODES)}", field="mode", value=mode)
    names = set()
    for s in sensors:
        f = f"sensors.{s.name}"
        if s.name in names:
            raise InputError("sensor names must be unique", field=f, value=s.name)
        names.add(s.name)
        if (s.model is None and len(s.idx) == 0) or any(not 0 <= int(i) < nx for i in s.idx):
            raise InputError(
                f"measured state indices must lie in 0..{nx - 1}", field=f + ".idx", value=s.idx
            )
        if int(s.period_steps) < 1:
            raise InputError(
                "period must be at least one step", field=f + ".period_steps", value=s.period_steps
            )
        if int(s.phase_steps) < 0:
            raise InputError(
                "phase must be non-negative", field=f + ".phase_steps", value=s.phase_steps
            )
        if int(s.delay_steps) < 0:
            raise InputError(
                "delay must be non-negative", field=f + ".delay_steps", value=s.delay_steps
            )
        if mode == "acquisition" and s.delay_steps != 0:
            raise InputError(
                "mode 'acquisition' fuses at acquisition: pass delay_steps = 0",
                field=f + ".delay_steps",
                value=s.delay_steps,
            )


def check_process_input(est: Estimator, n_inputs: int, nx: int = 12) -> None:
    """An estimator propagated by an IMU (``process_input``) needs exactly one process-input
    sensor and the paper's 12 states (no wind states): InputError naming ``filter.kind`` /
    ``filter.wind`` otherwise."""
    if not est.process_input:
        return
    if n_inputs != 1:
        raise InputError(
            f"filter kind {est.kind!r} is propagated by an IMU: the scenario needs exactly one "
            f'inertial sensor ([sensors.NAME] type = "inertial"), it has {n_inputs}',
            field="filter.kind",
            value=est.kind,
        )
    if nx != 12:
        raise InputError(
            f"filter kind {est.kind!r} does not estimate the wind", field="filter.wind",
            value="estimate",
        )  # fmt: skip


def step_keys(key, n_sensors: int) -> jax.Array:
    """``(1 + n_sensors, 2)`` keys of one filter step (``urbannav.sim.streams``): ``[0]`` the
    predict's (ENKF: ``N(0, Q)`` per member), ``[1 + j]`` the ``j``-th analysis key (ENKF: the
    perturbed observations of Eqs. B1-B2 of the sensor whose key index is ``j``).

    JAX's partitionable Threefry split (``jax_threefry_partitionable``, on by default) makes
    ``split(key, n)[j]`` independent of ``n``, so a key index keeps its key when sensors are
    added behind it (``urbannav.sim.streams.analysis_key_index``)."""
    return jax.random.split(key, 1 + n_sensors)


def make_filter(
    kind: str,
    *,
    step_fn: Callable,
    Q,
    sensors: tuple[FusedSensor, ...],
    mode: str = "clone",
    record_gain: bool = False,
    options: Any = None,
    ensemble_step_fn: Callable | None = None,
    dt_s: float | None = None,
    **overrides: Any,
) -> Filter:
    """Build the filter step for the engine.

    ``kind``: a registered estimator (``registry.kinds()``); ``options``: its Options (or a dict
    of its keys, e.g. a scenario's ``[filter]`` table); ``overrides``: keyword arguments of the
    estimator's ``build`` (e.g. ``particles``, ``variant``, ``localize`` for the ENKF,
    ``draw_initial`` for the EKF). ``step_fn(x (nx,), u) -> x_next (nx,)`` one discrete step of
    the process model; ``ensemble_step_fn`` the same step for estimators that apply it to many
    states at once (``Estimator.ensemble_step``; e.g. the unrolled RK4), default ``step_fn``;
    ``Q (nx, nx)`` process-noise covariance per step; ``sensors`` static tuple of
    :class:`FusedSensor`; ``mode`` delay handling (``"clone"``, ``"acquisition"``, ``"naive"``).
    ``dt_s``: the clock step (the sampling period of a process input is its period in steps
    times ``dt_s``). A sensor with ``process_input`` (an IMU) is never fused: an estimator with
    ``process_input`` (the INS) gets its arrival in ``predict`` (exactly one such sensor is
    then required), the others ignore it.
    ``record_gain``: report per sensor the Frobenius norm of the closed-form gain minus the gain
    the analysis applied (Appendix B; estimators with a ``gain_check``, i.e. the ENKF).

    Returns a :class:`Filter`: ``init(key, x0 (nx,), P0 (nx, nx)) -> fstate``;
    ``step(fstate, u (nu,), k (int scalar, unbatched), arrivals, key) -> (fstate, FilterInfo)``
    with ``arrivals`` a tuple (one per sensor) of ``(z (m,), sigma (m,), valid ()[, aux])``
    (``aux``: the measurement model's pytree for ``h(x, aux)``, e.g. GNSS satellites);
    ``mean(fstate) -> (nx,)``; ``mean_cov(fstate) -> ((nx,), (nx, nx))``.
    """
    sensors = tuple(sensors)
    Q = jnp.asarray(Q)
    nx = Q.shape[0]
    _check(sensors, mode, nx)
    opts = registry.make_options(kind, options)
    est = registry.build(kind, opts, **overrides)
    if record_gain and est.gain_check is None:
        raise InputError(
            "record_gain needs an estimator with a sample gain (Appendix B: the ENKF)",
            field="kind",
            value=kind,
        )
    g_shape: tuple[int, ...] = ()
    if record_gain:  # Appendix B in four forms: an EKF beside the ensemble as a second reference
        est = with_ekf_reference(est, registry.build("ekf"), step_fn)
        g_shape = (len(FORMS),)
    f_step = ensemble_step_fn if (est.ensemble_step and ensemble_step_fn) else step_fn
    inputs_at = [i for i, s in enumerate(sensors) if s.process_input]
    check_process_input(est, len(inputs_at), nx)
    if est.process_input and dt_s is None:
        raise ValueError("an estimator with a process input needs dt_s")
    use_clone = mode == "clone"
    per = []
    for s in sensors:
        need = sched.max_in_flight(s.schedule) if use_clone else 0
        if use_clone and s.slots is not None:
            if s.slots < need:
                raise ValueError(f"sensor {s.name}: {s.slots} clone slots, needs {need}")
            need = int(s.slots)
        per.append(need)
    offsets = []
    total = 0
    for c in per:
        offsets.append(total)
        total += c
    models = [s.meas_model for s in sensors]
    gated = [bool(s.gated) for s in sensors]

    def init(key, x0, P0):
        x0 = jnp.asarray(x0)
        return est.init(key, x0, jnp.asarray(P0, x0.dtype), total)

    def step(
        fstate, u, k, arrivals, key, schedules=None, key_index=None, gates=None, input_params=None
    ):
        """``schedules``: per sensor, the :class:`~urbannav.sensors.schedule.Schedule` as
        (traced) values, when a study varies them in one program; default the static ones.
        ``key_index``: ``(n_sensors,)`` int, the analysis key of each sensor (traced;
        :func:`urbannav.sim.streams.analysis_key_index`); default the sensor's position.
        ``gates``: ``(n_sensors,)`` the NIS thresholds of the gated sensors
        (:func:`urbannav.sensors.suite.gate_threshold`, traced; read for the sensors with
        ``FusedSensor.gated`` only): a measurement whose NIS exceeds it is not fused (the
        update is computed and discarded: the state stays the prior, a clone is released as
        after a fusion), for every estimator alike (its ``UpdateInfo.nis``).
        ``input_params``: per sensor, the filter-side traced options (``NoiseParams.options``)
        of the process-input sensor, read for an estimator with ``process_input``."""
        if any(gated) and gates is None:
            raise ValueError("a gated sensor needs the gates (n_sensors,) thresholds")
        if len(arrivals) != len(sensors):
            raise ValueError(f"expected {len(sensors)} arrivals, got {len(arrivals)}")
        if schedules is None:
            schedules = tuple(s.schedule for s in sensors)
        keys = step_keys(key, len(sensors))
        if key_index is None:
            analysis_keys = [keys[1 + i] for i in range(len(sensors))]
        else:
            analysis_keys = [keys[1 + key_index[i]] for i in range(len(sensors))]
        if est.process_input:  # static: propagated by the IMU's arrival (its period traced)
            j = inputs_at[0]
            z_in, _, valid_in = arrivals[j][:3]
            period_s = schedules[j].period_steps * jnp.asarray(dt_s, Q.dtype)
            pin = ProcessInput(z_in, valid_in, period_s, input_params[j])
            fstate = est.predict(fstate, u, f_step, Q, keys[0], inputs=pin)
        else:
            fstate = est.predict(fstate, u, f_step, Q, keys[0])
        dtype = est.mean_std(fstate)[0].dtype
        nan = jnp.asarray(jnp.nan, dtype)
        nis_all, gerr_all, gnorm_all, rej_all = [], [], [], []
        for i in range(len(sensors)):
            if i in inputs_at:  # static: a process input is not fused
                nis_all.append(nan)
                rej_all.append(jnp.zeros((), bool))
                if record_gain:
                    gerr_all.append(jnp.full(g_shape, jnp.nan, dtype))
                    gnorm_all.append(jnp.full(g_shape, jnp.nan, dtype))
                continue
            z, sigma, valid = arrivals[i][:3]
            # the measurement model's per-acquisition pytree (GNSS), () -> None for the rest
            aux = arrivals[i][3] if len(arrivals[i]) > 3 else ()
            aux = None if aux == () else aux
            c = per[i]
            schedule = schedules[i]
            if c > 0:
                k_acq = k - schedule.delay_steps
                slot = offsets[i] + sched.slot_of(schedule, k_acq, c)
            else:
                slot = None

            def fuse(
                fs,
                z=z,
                sigma=sigma,
                valid=valid,
                kk=analysis_keys[i],
                slot=slot,
                mm=models[i],
                aux=aux,
                gamma=gates[i] if gated[i] else None,  # the NIS threshold, traced
            ):
                if slot is not None:  # a slot never filled (acquired before the start) is skipped
                    valid = jnp.logical_and(valid, est.occupied(fs)[slot])
                if aux is None:
                    out, inf = est.update(fs, mm, z, sigma, valid, slot, kk)
                else:
                    out, inf = est.update(fs, mm, z, sigma, valid, slot, kk, aux)
                rejected = jnp.zeros((), bool)
                if gamma is not None:  # static: the chi-square test of the NIS (issue 33)
                    rejected = valid & ~(inf.nis <= gamma)
                    out = jax.tree_util.tree_map(lambda a, b: jnp.where(rejected, b, a), out, fs)
                if slot is not None:
                    out = est.release(out, slot)
                gains = ()
                if record_gain:
                    if aux is None:
                        ge, gn = est.gain_check(fs, mm, sigma, slot, inf)
                    else:
                        ge, gn = est.gain_check(fs, mm, sigma, slot, inf, aux)
                    gains = (jnp.where(valid, ge, nan), jnp.where(valid, gn, nan))
                flags = (rejected,) if gamma is not None else ()
                return out, (inf.nis.astype(dtype), *gains, *flags)

            g_nan = jnp.full(g_shape, jnp.nan, dtype)
            skip = (nan, g_nan, g_nan) if record_gain else (nan,)
            if gated[i]:  # static
                skip = (*skip, jnp.zeros((), bool))
            due = sched.is_arrival(schedule, k)
            fstate, res = lax.cond(due, fuse, lambda fs, skip=skip: (fs, skip), fstate)
            nis_all.append(res[0])
            if record_gain:
                gerr_all.append(res[1])
                gnorm_all.append(res[2])
            rej_all.append(res[-1] if gated[i] else jnp.zeros((), bool))
            if c > 0:
                slot_a = offsets[i] + sched.slot_of(schedule, k, c)
                fstate = lax.cond(
                    sched.is_acquisition(schedule, k),
                    lambda fs, sa=slot_a: est.clone(fs, sa),
                    lambda fs: fs,
                    fstate,
                )
        xm, sd = est.mean_std(fstate)
        nis_vec = jnp.stack(nis_all) if nis_all else jnp.zeros((0,), dtype)
        rej = jnp.stack(rej_all) if any(gated) else None
        if record_gain and sensors:
            gerr, gnorm = jnp.stack(gerr_all), jnp.stack(gnorm_all)
            return fstate, FilterInfo(xm, sd, nis_vec, gerr, gnorm, rejected=rej)
        return fstate, FilterInfo(xm, sd, nis_vec, rejected=rej)

    def mean(fstate):
        return est.mean_std(fstate)[0]

    return Filter(init, step, mean, total, tuple(offsets), kind, mode, est.mean_cov, est, opts)
