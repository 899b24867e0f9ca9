"""A magnetometer heading (issue 32, item 2; MODELS.md section 8): heading with a hard-iron
offset, a drifting bias and a disturbance near buildings.

``z = psi + c + b_j + D(d) xi_j + sigma v``: the true heading ``psi``; ``c ~ N(0,
hard_iron_deg^2)`` drawn once per run (the heading error a residual hard-iron offset leaves
after calibration); a first-order Gauss-Markov bias ``b_j`` (``bias_sigma_deg``,
``bias_tau_s``: soft iron and temperature); the urban disturbance ``D(d) xi_j`` near steel and
concrete, ``D(d) = disturbance_deg * exp(-d / disturbance_range_m)`` with ``d`` the distance to
the nearest wall (left or right, the environment's; ``inf`` in the open: none) and ``xi`` a
unit Gauss-Markov process of correlation time ``disturbance_tau_s`` (the field changes as the
aircraft passes structure); white noise of ``noise.psi`` by ALT/SL class. MODELS.md gives
"several degrees near steel buildings"; the exponential law in the wall distance and its
numbers are our interpretation (docs/paper-notes.md), not a published model.

Fused by the model-based filters as a table sensor of ``psi`` (its ``noise.psi`` or
``filter_noise.psi``); the bias settings are traced (``NoiseParams.options``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from pydantic import Field

from urbannav.measurement import MeasModel
from urbannav.sensors.types import table as _table
from urbannav.sensors.types.baro import setting
from urbannav.sensors.types.base import SensorModel
from urbannav.sensors.types.gauss_markov import gm_init, gm_step

DEG = math.pi / 180.0
SCHEMA: dict[str, tuple[Any, Any]] = {
    "hard_iron_deg": (
        float | None,
        Field(None, ge=0.0, le=180.0, description="magnetometer: hard-iron heading 1-sigma, 2"),
    ),
    "bias_sigma_deg": (
        float | None,
        Field(None, ge=0.0, le=180.0, description="magnetometer: drifting bias 1-sigma (deg), 1"),
    ),
    "disturbance_deg": (
        float | None,
        Field(None, ge=0.0, le=180.0, description="magnetometer: disturbance at a wall (deg), 5"),
    ),
    "disturbance_range_m": (
        float | None,
        Field(None, gt=0.0, le=1.0e4, description="magnetometer: disturbance decay length, 5 m"),
    ),
    "disturbance_tau_s": (
        float | None,
        Field(None, gt=0.0, le=1.0e7, description="magnetometer: disturbance correlation, 1 s"),
    ),
}
#: its keys, and ``bias_tau_s`` (declared by the barometer, :mod:`.baro`)
FIELDS: tuple[str, ...] = ("hard_iron_deg", "bias_sigma_deg", "bias_tau_s", *tuple(SCHEMA)[2:])
DEFAULTS = {
    "hard_iron_deg": 2.0,
    "bias_sigma_deg": 1.0,
    "bias_tau_s": 600.0,
    "disturbance_deg": 5.0,
    "disturbance_range_m": 5.0,
    "disturbance_tau_s": 1.0,
}


@dataclasses.dataclass(frozen=True)
class MagParams:
    """Settings of a magnetometer instance (degrees, metres, seconds as given)."""

    hard_iron_deg: float
    bias_sigma_deg: float
    bias_tau_s: float
    disturbance_deg: float
    disturbance_range_m: float
    disturbance_tau_s: float


class MagOptions(NamedTuple):
    """Traced settings (``NoiseParams.options``), SI (rad, m, s)."""

    hard_iron: Any
    sigma: Any
    tau_s: Any
    disturbance: Any
    range_m: Any
    disturbance_tau_s: Any


class MagState(NamedTuple):
    """One run's error process: ``offset (1,)`` hard iron, ``bias (1,)`` the Gauss-Markov
    bias, ``xi (1,)`` the unit disturbance process."""

    offset: Any
    bias: Any
    xi: Any


def configure(cfg, d, rate_hz: float, prefix: str):
    res = _table.configure(cfg, d, rate_hz, prefix)
    return res._replace(extra=MagParams(*(setting(cfg, k, prefix, DEFAULTS) for k in FIELDS)))


def traced_options(inst, dtype, filter: bool = False) -> MagOptions:
    p: MagParams = inst.extra
    f = [p.hard_iron_deg * DEG, p.bias_sigma_deg * DEG, p.bias_tau_s, p.disturbance_deg * DEG,
         p.disturbance_range_m, p.disturbance_tau_s]  # fmt: skip
    return MagOptions(*(jnp.asarray(v, dtype) for v in f))


def init_state(inst, key, dtype, params) -> MagState:
    o: MagOptions = params.options
    k_c, k_b, k_x = jax.random.split(key, 3)
    return MagState(
        gm_init(k_c, o.hard_iron, (inst.m,), dtype),
        gm_init(k_b, o.sigma, (inst.m,), dtype),
        gm_init(k_x, 1.0, (inst.m,), dtype),
    )


def advance_state(inst, state: MagState, key, period_s, dtype, params) -> MagState:
    o: MagOptions = params.options
    k_b, k_x = jax.random.split(key)
    return state._replace(
        bias=gm_step(state.bias, k_b, o.sigma, o.tau_s, period_s),
        xi=gm_step(state.xi, k_x, 1.0, o.disturbance_tau_s, period_s),
    )


def disturbance_sigma(env, o: MagOptions, dtype):
    """``D(d) = disturbance * exp(-d / range)``, ``d`` the nearer wall (0 with none)."""
    d = jnp.minimum(jnp.asarray(env.wall_left_m, dtype), jnp.asarray(env.wall_right_m, dtype))
    return o.disturbance * jnp.exp(-d / o.range_m)


def state_error(inst, state: MagState, x_true, env, dtype, params):
    o: MagOptions = params.options
    return state.offset + state.bias + disturbance_sigma(env, o, dtype) * state.xi


class MagnetometerModel(SensorModel):
    """Heading with a hard-iron offset, a drifting bias and the urban disturbance."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    configure = staticmethod(configure)
    traced_options = staticmethod(traced_options)
    init_state = staticmethod(init_state)
    advance_state = staticmethod(advance_state)
    state_error = staticmethod(state_error)

    def meas_model(self, inst) -> MeasModel:
        return _table.meas_model(inst)

    def structure(self, inst):
        return dataclasses.replace(inst, extra=MagParams(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


MODEL = MagnetometerModel()
