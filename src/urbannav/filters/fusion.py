"""The filter step the engine calls every time step: predict, then fuse the sensors' arrivals.

``make_filter(kind, *, step_fn, Q, sensors, ...)`` closes over the static sensor schedule and
returns a :class:`Filter` with ``init(key, x0, P0)``, ``step(fstate, u, k, arrivals, key)`` and
``mean(fstate)``. Order within step ``k``:

1. predict (EKF, Eqs. 8-9) or forecast (ENKF, Eq. 13);
2. for each sensor, in the given order: fuse the measurement that arrives at ``k`` (if the
   schedule says one arrives), then, in ``mode="clone"``, clone the current state into the
   sensor's slot if it acquires at ``k`` (so one slot suffices when delay == period).

Modes (static): ``"clone"`` fuses a delayed measurement against the clone taken at its
acquisition (stochastic cloning, Sec. III.E); ``"acquisition"`` is the paper's "no delay"
columns: the engine passes ``delay_steps = 0`` and each measurement is fused at its acquisition;
``"naive"`` fuses a delayed measurement against the current state at its arrival.

Schedule predicates depend on the unbatched scan counter ``k`` only and gate ``lax.cond``; under
``vmap`` over runs they stay real conditionals, so sensors that are not due cost nothing. The
per-run ``valid`` flag of each arrival is a mask.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from urbannav.errors import InputError
from urbannav.filters import delayed, ekf, enkf, linalg

KINDS = ("ekf", "enkf")
MODES = ("clone", "acquisition", "naive")


class FusedSensor(NamedTuple):
    """Static description of one sensor as the filter sees it.

    ``idx``: measured state indices (Eq. 4's ``H`` rows select them); ``period_steps`` ≥ 1;
    ``phase_steps`` ≥ 0: first acquisition step; ``delay_steps`` ≥ 0: arrival − acquisition.
    """

    name: str
    idx: tuple[int, ...]
    period_steps: int
    phase_steps: int = 0
    delay_steps: int = 0


class FilterInfo(NamedTuple):
    """Per-step output: ``mean (nx,)``, ``std (nx,)`` of the current state after the step, and
    ``nis (n_sensors,)`` (NaN for sensors with nothing fused at this step)."""

    mean: jnp.ndarray
    std: jnp.ndarray
    nis: jnp.ndarray
    #: with ``record_gain`` (ENKF): ``||K_closed-form - K_ensemble||_F`` and ``||K_closed-form||_F``
    #: per sensor fused at this step (NaN otherwise), Appendix B; else None.
    gain_error: jnp.ndarray | None = None
    gain_norm: jnp.ndarray | None = None


class Filter(NamedTuple):
    """Functions returned by :func:`make_filter` plus the static slot layout."""

    init: Callable[..., Any]
    step: Callable[..., Any]
    mean: Callable[..., Any]
    n_slots: int
    slot_offsets: tuple[int, ...]
    kind: str
    mode: str


def _check(kind, sensors, particles, variant, mode, nx):
    if kind not in KINDS:
        raise InputError(f"filter kind must be one of {', '.join(KINDS)}", field="kind", value=kind)
    if mode not in MODES:
        raise InputError(f"filter mode must be one of {', '.join(MODES)}", field="mode", value=mode)
    if kind == "enkf":
        if variant not in enkf.VARIANTS:
            raise InputError(
                f"ENKF variant must be one of {', '.join(enkf.VARIANTS)}",
                field="variant",
                value=variant,
            )
        if int(particles) < 2:
            raise InputError(
                "the ENKF needs at least 2 particles", field="particles", value=particles
            )
    names = set()
    for s in sensors:
        f = f"sensors.{s.name}"
        if s.name in names:
            raise InputError("sensor names must be unique", field=f, value=s.name)
        names.add(s.name)
        if len(s.idx) == 0 or any(not 0 <= int(i) < nx for i in s.idx):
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


def _diagonal_if_diagonal(Q):
    """``diag(Q) (nx,)`` when ``Q (nx, nx)`` is a concrete diagonal matrix, else ``Q`` itself.

    The ENKF then draws its process noise as ``sqrt(q_i) N(0, 1)`` row by row instead of
    ``chol(Q) @ N(0, I)`` (an ``nx x nx`` matmul per member per step); the two agree to
    rounding (``cov_sqrt``'s jitter). A traced ``Q`` is returned unchanged.
    """
    if Q.ndim != 2:
        return Q
    try:
        Qn = np.asarray(Q)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return Q
    if np.any(Qn != np.diag(np.diag(Qn))):
        return Q
    return jnp.asarray(np.diag(Qn), Q.dtype)


def make_filter(
    kind: str,
    *,
    step_fn: Callable,
    Q,
    sensors: tuple[FusedSensor, ...],
    particles: int = 1000,
    variant: str = "paper",
    mode: str = "clone",
    inflation: float = 1.0,
    draw_initial: bool = True,
    record_gain: bool = False,
    localize: tuple[int, ...] = (),
) -> Filter:
    """Build the filter step for the engine.

    ``step_fn(x (nx,), u) -> x_next (nx,)`` one discrete step of the process model; ``Q (nx, nx)``
    process-noise covariance per step (the ENKF also accepts its diagonal ``(nx,)``);
    ``sensors`` static tuple of :class:`FusedSensor`; ``particles`` ENKF members ``M``;
    ``variant`` ENKF analysis (``"paper"``, ``"exact-r"``, ``"sqrt"``); ``mode`` delay handling
    (``"clone"``, ``"acquisition"``, ``"naive"``); ``inflation`` ENKF multiplicative inflation;
    ``draw_initial`` (EKF only): draw the initial estimate from ``N(x0, P0)`` as the paper does
    (Sec. III.E.1); the ENKF always draws its members from ``N(x0, P0)``.
    ``record_gain`` (ENKF only): report per sensor the Frobenius norm of the closed-form gain
    (``enkf.closed_form_gain``: the forecast ensemble's sample covariance, exact R) minus the
    gain the analysis applied (Eqs. B1-B2), for Appendix B.
    ``localize`` (ENKF only): state indices (e.g. ``(0, 1)``, horizontal position) that a sensor
    measuring none of them may not update, in every block (``enkf.analysis``'s ``gain_mask``).

    Returns a :class:`Filter`: ``init(key, x0 (nx,), P0 (nx, nx)) -> fstate``;
    ``step(fstate, u (nu,), k (int scalar, unbatched), arrivals, key) -> (fstate, FilterInfo)``
    with ``arrivals`` a tuple (one per sensor) of ``(z (m,), sigma (m,), valid ())``;
    ``mean(fstate) -> (nx,)``.
    """
    sensors = tuple(sensors)
    Q = jnp.asarray(Q)
    nx = Q.shape[0]
    _check(kind, sensors, particles, variant, mode, nx)
    if record_gain and kind != "enkf":
        raise InputError("record_gain is for the ENKF (Appendix B)", field="kind", value=kind)
    use_clone = mode == "clone"
    per = [delayed.n_slots_for(s.period_steps, s.delay_steps) if use_clone else 0 for s in sensors]
    offsets = []
    total = 0
    for c in per:
        offsets.append(total)
        total += c
    M = int(particles)
    mod = ekf if kind == "ekf" else enkf
    localize = tuple(int(i) for i in localize)
    if localize and kind != "enkf":
        raise InputError("localisation is for the ENKF", field="kind", value=kind)
    if localize and variant == "sqrt":
        raise InputError(
            "localisation needs a stochastic ENKF variant", field="variant", value=variant
        )
    masks = []
    for s in sensors:
        if localize and not set(localize) & {int(j) for j in s.idx}:
            mk = np.ones(nx * (1 + total))
            for b in range(1 + total):
                mk[[b * nx + i for i in localize]] = 0.0
            masks.append(mk)
        else:
            masks.append(None)
    Q_fore = _diagonal_if_diagonal(Q) if kind == "enkf" else Q

    def init(key, x0, P0):
        x0 = jnp.asarray(x0)
        P0 = jnp.asarray(P0, x0.dtype)
        if kind == "ekf":
            if draw_initial:
                x0 = x0 + linalg.cov_sqrt(P0) @ jax.random.normal(key, x0.shape, x0.dtype)
            return ekf.init(x0, P0, total)
        return enkf.init(key, x0, P0, M, total)

    def _fuse(fs, z, sigma, valid, key, slot, idx, mask):
        if kind == "ekf":
            return ekf.update(fs, z, idx, sigma, valid, slot=slot)
        return enkf.analysis(
            fs,
            z,
            idx,
            sigma,
            valid,
            key,
            slot=slot,
            variant=variant,
            inflation=inflation,
            gain_mask=mask,
        )

    def step(fstate, u, k, arrivals, key):
        if len(arrivals) != len(sensors):
            raise ValueError(f"expected {len(sensors)} arrivals, got {len(arrivals)}")
        keys = jax.random.split(key, 1 + len(sensors))
        if kind == "ekf":
            fstate = ekf.predict(fstate, u, step_fn, Q)
        else:
            fstate = enkf.forecast(fstate, u, step_fn, Q_fore, keys[0])
        dtype = fstate.x.dtype if kind == "ekf" else fstate.X.dtype
        nan = jnp.asarray(jnp.nan, dtype)
        nis_all, gerr_all, gnorm_all = [], [], []
        for i, s in enumerate(sensors):
            z, sigma, valid = arrivals[i]
            idx_i = tuple(int(j) for j in s.idx)
            c = per[i]
            delay = s.delay_steps if mode != "acquisition" else 0
            due = delayed.is_arrival(k, s.period_steps, s.phase_steps, delay)
            if c > 0:
                slot = offsets[i] + delayed.slot_of(k - delay, s.period_steps, s.phase_steps, c)
            else:
                slot = None

            def fuse(
                fs,
                z=z,
                sigma=sigma,
                valid=valid,
                kk=keys[1 + i],
                slot=slot,
                idx=idx_i,
                mask=masks[i],
            ):
                if slot is not None:  # a slot never filled (acquired before the start) is skipped
                    valid = jnp.logical_and(valid, fs.occupied[slot])
                out, inf = _fuse(fs, z, sigma, valid, kk, slot, idx, mask)
                if slot is not None:
                    out = mod.release(out, slot)
                gains = ()
                if record_gain:
                    Kc = enkf.closed_form_gain(fs, idx, sigma, slot)
                    ge = jnp.sqrt(jnp.sum((Kc - inf.K) ** 2))
                    gn = jnp.sqrt(jnp.sum(Kc**2))
                    gains = (jnp.where(valid, ge, nan), jnp.where(valid, gn, nan))
                return out, (inf.nis.astype(dtype), *gains)

            skip = (nan, nan, nan) if record_gain else (nan,)
            fstate, res = lax.cond(due, fuse, lambda fs, skip=skip: (fs, skip), fstate)
            nis_all.append(res[0])
            if record_gain:
                gerr_all.append(res[1])
                gnorm_all.append(res[2])
            if c > 0:
                acq = delayed.is_acquisition(k, s.period_steps, s.phase_steps)
                slot_a = offsets[i] + delayed.slot_of(k, s.period_steps, s.phase_steps, c)
                fstate = lax.cond(
                    acq, lambda fs, sa=slot_a: mod.clone(fs, sa), lambda fs: fs, fstate
                )
        if kind == "ekf":
            xm, P = ekf.mean_cov(fstate)
            sd = jnp.sqrt(jnp.clip(jnp.diag(P), 0))
        else:
            xm, sd = enkf.mean_std(fstate)
        nis_vec = jnp.stack(nis_all) if nis_all else jnp.zeros((0,), dtype)
        if record_gain and sensors:
            return fstate, FilterInfo(xm, sd, nis_vec, jnp.stack(gerr_all), jnp.stack(gnorm_all))
        return fstate, FilterInfo(xm, sd, nis_vec)

    def mean(fstate):
        if kind == "ekf":
            return ekf.mean_cov(fstate)[0]
        return enkf.mean_std(fstate)[0]

    return Filter(init, step, mean, total, tuple(offsets), kind, mode)
