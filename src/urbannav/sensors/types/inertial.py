"""A strapdown IMU (3-axis accelerometer + 3-axis gyro) with its error processes (issue 32, item 1).

At each acquisition it samples the truth's specific force ``f_b = C_bn (a_n - g_n)`` and body
rates ``w_b = (p, q, r)`` (:mod:`urbannav.vehicle.specific_force`; the engine puts ``f_b`` in
the environment, ``Env.specific_force_b``, for a model that :attr:`senses_specific_force`) and
returns ``z = [f_meas (3,), w_meas (3,)]`` (m/s^2, rad/s) with the error model of
:mod:`urbannav.ins.imu_errors` (IEEE Std 952/1293 terms)::

    f_meas = (I + S_a)(I + M_a) f_b + b_to,a + b_gm,a + b_rw,a + n_a,    n_a ~ N(0, N_a^2 / T)

and likewise for the gyro; turn-on biases, scale factors and misalignments drawn once per run,
the Gauss-Markov bias instability and the random walks advanced over each sampling period
``T`` (exact discretisation), white noise of density ``N`` averaged over ``T``. Every process
has its own PRNG stream (:func:`urbannav.ins.imu_errors.sample_normals`); the per-run draws and
the processes' state live in the engine's carry (:meth:`SensorModel.init_state`). The error
parameters come from the IMU catalogue (:mod:`urbannav.ins.imu_catalogue`, ``imu_parts.toml``:
datasheet parts and the grades of El-Sheimy & Youssef 2020) by ``part = "..."`` or ``grade =
"consumer" | "industrial" | "tactical" | "navigation"`` (default part :data:`DEFAULT_PART`),
with any field of :class:`~urbannav.ins.imu_catalogue.ImuSpec` overridden by ``imu = {...}``
(SI names, a number for all axes or three). They are traced engine inputs
(``NoiseParams.options`` = :class:`~urbannav.ins.imu_errors.ImuParams`): a study over parts
shares one program.

The IMU is a *process input*, not a measurement (:attr:`process_input`): an estimator that is
propagated by it (``filter.kind = "ins"``) takes its samples in ``predict``; the model-based
filters (EKF, ENKF, UKF) fly the aircraft model and do not fuse it. Its measurement model, for
completeness, is the quasi-static one an attitude filter would use, ``h(x) = [C_bn (0, 0, -g),
p, q, r]`` (no acceleration), with the white sigma ``N sqrt(rate)`` as its stated sigma.

The sampling rate divides the simulation rate (every step by default: 100 Hz at the paper's
``dt = 0.01 s``); the IMU has no delay (its samples drive the navigation at their time).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import Field

from urbannav.errors import InputError
from urbannav.ins import imu_errors
from urbannav.ins.imu_catalogue import GRADES, ImuSpec, resolve_imu
from urbannav.measurement import MeasModel
from urbannav.sensors.types import Resolved
from urbannav.sensors.types.base import SensorModel
from urbannav.states import PHI, THETA
from urbannav.states import P as P_IDX
from urbannav.states import Q as Q_IDX
from urbannav.states import R as R_IDX

#: the part an ``inertial`` sensor has when the scenario names neither a part nor a grade
DEFAULT_PART = "icm42688p"
#: gravity of the quasi-static measurement model (the aircraft model's ``g_mps2``)
G_MPS2 = 9.81

SCHEMA: dict[str, tuple[Any, Any]] = {
    "part": (
        str | None,
        Field(None, description="inertial: an IMU part of the catalogue (urbannav sensors)"),
    ),
    "grade": (
        str | None,
        Field(None, description=f"inertial: an IMU grade ({', '.join(GRADES)})"),
    ),
    "imu": (
        dict[str, Any] | None,
        Field(None, description="inertial: error parameters overridden (ImuSpec fields, SI)"),
    ),
}
FIELDS: tuple[str, ...] = tuple(SCHEMA)
STATES = ("p", "q", "r")
#: the IMU's biases, accelerometers (m/s^2) then gyros (rad/s), as recorded
BIAS_NAMES = tuple(f"b_{s}_{a}" for s in ("a", "g") for a in ("x", "y", "z"))


@dataclasses.dataclass(frozen=True)
class InertialParams:
    """The IMU of an instance: its resolved :class:`ImuSpec` (hashable, frozen)."""

    spec: ImuSpec | None


class InertialState(NamedTuple):
    """One run's IMU errors: the per-run draws and the processes at the next sample."""

    consts: imu_errors.ImuConstants
    process: imu_errors.ImuState


def _spec(cfg, prefix: str) -> ImuSpec:
    part, grade, over = cfg.part, cfg.grade, dict(cfg.imu or {})
    if part is not None and grade is not None:
        raise InputError("give part or grade, not both", field=f"{prefix}.grade", value=grade)
    if part is None and grade is None:
        part = DEFAULT_PART
    try:
        return resolve_imu(part=part, grade=grade, **over)
    except InputError as ex:  # imu.part / imu.grade / imu.<field> -> the scenario's field
        key = ex.field.removeprefix("imu.")
        field = f"{prefix}.{key}" if key in ("part", "grade") else f"{prefix}.imu.{key}"
        raise InputError(ex.message, field=field, value=ex.value) from None


def white_sigma(spec: ImuSpec, rate_hz: float) -> np.ndarray:
    """``(6,)`` the white noise's 1-sigma per sample, ``N sqrt(rate)`` (accelerometers, then
    gyros)."""
    n = np.concatenate([spec.accel_noise_density_mps2_rthz, spec.gyro_noise_density_rps_rthz])
    return n * math.sqrt(rate_hz)


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """The IMU's spec from the catalogue and the overrides; its sampling period in whole steps
    and no delay (the schedule checks the rest)."""
    spec = _spec(cfg, prefix)
    delay = d.delay_s if cfg.delay_s is None else float(cfg.delay_s)
    if delay != 0.0:
        raise InputError(
            "an IMU has no delay: its samples propagate the navigation", field=f"{prefix}.delay_s",
            value=delay,
        )  # fmt: skip
    sig = white_sigma(spec, rate_hz)
    tables = np.broadcast_to(sig[:, None, None], (6, 3, 3))
    return Resolved(STATES, (P_IDX, Q_IDX, R_IDX), tables, tables, InertialParams(spec))


def traced_options(inst, dtype, filter: bool = False) -> imu_errors.ImuParams:
    """The IMU's error parameters as arrays (the filter assumes the datasheet's, the truth's)."""
    return imu_errors.imu_params(inst.extra.spec, dtype)


def quasi_static(x, aux=None):
    """``[C_bn (0, 0, -g) (3,), p, q, r]``: what the IMU reads in unaccelerated flight."""
    phi, theta = x[PHI], x[THETA]
    del aux
    g = jnp.asarray(G_MPS2, x.dtype)
    f = jnp.stack(
        [g * jnp.sin(theta), -g * jnp.cos(theta) * jnp.sin(phi), -g * jnp.cos(theta) * jnp.cos(phi)]
    )
    return jnp.concatenate([f, x[P_IDX : R_IDX + 1]])


def init_state(inst, key, dtype, params) -> InertialState:
    """The run's turn-on biases, scale factors and misalignments and the stationary start of
    the Gauss-Markov biases (:mod:`urbannav.ins.imu_errors`), from the sensor's state key."""
    p: imu_errors.ImuParams = params.options
    consts = imu_errors.draw_constants(p, jax.random.fold_in(key, 0))
    return InertialState(consts, imu_errors.initial_state(p, jax.random.fold_in(key, 1)))


def acquire_with_state(
    inst, x_true, env, key, state_key, period_s, dtype, state, params, filter_params
):
    """One sample: :func:`urbannav.ins.imu_errors.step_normals` of the truth's ``(f_b, w_b)``
    with this sample's normals from ``state_key`` (its six streams); the processes advanced
    over ``period_s`` for the next sample. ``((z (6,), sigma (6,), valid, ()), state)``."""
    del key
    f_b = getattr(env, "specific_force_b", None)
    if f_b is None:
        raise ValueError(
            f"sensor {inst.name}: an inertial sensor needs the truth's specific force in "
            "Env.specific_force_b (the engine sets it)"
        )
    p: imu_errors.ImuParams = params.options
    z = imu_errors.sample_normals(state_key, dtype)
    w_b = x_true[P_IDX : R_IDX + 1].astype(dtype)
    proc, f_meas, w_meas = imu_errors.step_normals(
        p, state.consts, period_s, state.process, z, jnp.asarray(f_b, dtype), w_b
    )
    fp: imu_errors.ImuParams = filter_params.options
    sigma = jnp.concatenate([fp.accel.noise_density, fp.gyro.noise_density]) / jnp.sqrt(period_s)
    avail = params.available[0, 0]  # every class alike (an IMU needs no sky)
    out = (jnp.concatenate([f_meas, w_meas]).astype(dtype), sigma.astype(dtype), avail, ())
    return out, state._replace(process=proc)


def bias(state: InertialState):
    """``(6,)`` the run's total bias at the latest sample, accelerometers then gyros: turn-on
    plus Gauss-Markov plus random walk (what an INS estimates as ``b_a``, ``b_g``)."""
    pr = state.process
    return jnp.concatenate(
        [
            state.consts.accel_bias + pr.accel_gm + pr.accel_rw,
            state.consts.gyro_bias + pr.gyro_gm + pr.gyro_rw,
        ]
    )


class InertialModel(SensorModel):
    """A strapdown IMU with its error processes, a process input (module docstring)."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    senses_specific_force = True
    process_input = True
    configure = staticmethod(configure)
    traced_options = staticmethod(traced_options)
    init_state = staticmethod(init_state)
    acquire_with_state = staticmethod(acquire_with_state)

    def meas_model(self, inst) -> MeasModel:
        return MeasModel(h=quasi_static)

    def truth_names(self, inst) -> tuple[str, ...]:
        """The total biases :func:`bias` records (``b_a_x`` ... ``b_g_z``)."""
        return BIAS_NAMES

    def truth_values(self, inst, state):
        return bias(state)

    def state_error(self, inst, state, x_true, env, dtype, params):
        """Not used: the IMU has its own stateful acquisition (:func:`acquire_with_state`)."""
        raise NotImplementedError("the inertial sensor acquires through acquire_with_state")

    def sigma_valid(self, inst, env, p, dtype):
        """The white sigma of the table (every class alike) and the availability."""
        return p.sigma_table[:, 0, 0], p.available[0, 0]

    def structure(self, inst):
        """The instance without its (traced) error parameters."""
        return dataclasses.replace(inst, extra=InertialParams(None))


MODEL = InertialModel()
