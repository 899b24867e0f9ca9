"""A barometric altimeter: height with a bias that drifts (issue 32, item 2; MODELS.md section 8).

``z = h + c + b_j + sigma v``: the true height ``h``, a turn-on offset ``c ~ N(0,
turn_on_sigma_m^2)`` drawn once per run (the error of the ground calibration), a first-order
Gauss-Markov bias ``b_j`` (stationary 1-sigma ``bias_sigma_m``, correlation time
``bias_tau_s``: weather and temperature, "metres over minutes"; :mod:`.gauss_markov`) and white
noise of the catalogue's ``noise.h`` sigma (by ALT/SL class like every table sensor, the base
class's ``sigma_valid``). The model-based filters fuse it as a table sensor of ``noise.h`` (or
``filter_noise.h``): they do not model the bias, so a user who flies a baro sets the filter's
sigma to cover it (or sees the mismatch in the NEES). The canyon's own pressure field (the
dynamic pressure of the wind between buildings) is not modelled.

The bias parameters are traced engine inputs (``NoiseParams.options``): a study over them
shares one program. Defaults (``DEFAULTS``; interpretation, docs/paper-notes.md): turn-on 2 m,
drift 1 m with 300 s.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from pydantic import Field

from urbannav.errors import InputError
from urbannav.measurement import MeasModel
from urbannav.sensors.types import table as _table
from urbannav.sensors.types.base import SensorModel
from urbannav.sensors.types.gauss_markov import gm_init, gm_step

#: the barometer's own scenario keys
SCHEMA: dict[str, tuple[Any, Any]] = {
    "turn_on_sigma_m": (
        float | None,
        Field(None, ge=0.0, le=1.0e3, description="baro: turn-on offset 1-sigma (m), 2"),
    ),
    "bias_sigma_m": (
        float | None,
        Field(None, ge=0.0, le=1.0e3, description="baro: drifting bias 1-sigma (m), 1"),
    ),
    "bias_tau_s": (
        float | None,
        Field(None, gt=0.0, le=1.0e7, description="baro, magnetometer: bias correlation time (s)"),
    ),
}
FIELDS: tuple[str, ...] = tuple(SCHEMA)
DEFAULTS = {"turn_on_sigma_m": 2.0, "bias_sigma_m": 1.0, "bias_tau_s": 300.0}


@dataclasses.dataclass(frozen=True)
class BaroParams:
    """The bias settings of a baro instance (SI); traced as :class:`BiasOptions`."""

    turn_on_sigma_m: float
    bias_sigma_m: float
    bias_tau_s: float


class BiasOptions(NamedTuple):
    """Traced bias settings (``NoiseParams.options``): ``turn_on``, ``sigma`` (same unit as the
    measured state), ``tau_s``."""

    turn_on: Any
    sigma: Any
    tau_s: Any


class BiasState(NamedTuple):
    """The error process of one run: ``offset (m,)`` (turn-on, constant), ``bias (m,)`` (the
    Gauss-Markov bias at the latest acquisition)."""

    offset: Any
    bias: Any


def setting(cfg, key: str, prefix: str, defaults=DEFAULTS) -> float:
    """A bias setting of ``cfg`` (its default when unset), finite and in range."""
    v = getattr(cfg, key)
    v = defaults[key] if v is None else float(v)
    if not (v == v and abs(v) != float("inf")):
        raise InputError("must be a finite number", field=f"{prefix}.{key}", value=v)
    return v


def configure(cfg, d, rate_hz: float, prefix: str):
    """The white noise as a table sensor (``noise.h``), the bias settings as ``extra``."""
    res = _table.configure(cfg, d, rate_hz, prefix)
    p = BaroParams(*(setting(cfg, k, prefix) for k in FIELDS))
    return res._replace(extra=p)


def traced_options(inst, dtype, filter: bool = False) -> BiasOptions:
    p: BaroParams = inst.extra
    return BiasOptions(
        jnp.asarray(p.turn_on_sigma_m, dtype),
        jnp.asarray(p.bias_sigma_m, dtype),
        jnp.asarray(p.bias_tau_s, dtype),
    )


def init_state(inst, key, dtype, params) -> BiasState:
    """The turn-on offset and the stationary bias of one run."""
    o: BiasOptions = params.options
    k_c, k_b = jax.random.split(key)
    return BiasState(
        gm_init(k_c, o.turn_on, (inst.m,), dtype), gm_init(k_b, o.sigma, (inst.m,), dtype)
    )


def advance_state(inst, state: BiasState, key, period_s, dtype, params) -> BiasState:
    o: BiasOptions = params.options
    return state._replace(bias=gm_step(state.bias, key, o.sigma, o.tau_s, period_s))


def state_error(inst, state: BiasState, x_true, env, dtype, params):
    return state.offset + state.bias


class BaroModel(SensorModel):
    """Height with a turn-on offset and a Gauss-Markov bias (module docstring)."""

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
        """The instance without its traced bias settings."""
        return dataclasses.replace(inst, extra=BaroParams(0.0, 0.0, 0.0))


MODEL = BaroModel()
