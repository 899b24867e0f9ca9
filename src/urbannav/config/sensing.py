"""``[sensors.NAME]`` and ``[filter]`` of a scenario: the sensor instances (Tables 1, 4-6) and
the estimator (Sec. III.E), each extended by its plugin's own keys."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from urbannav.config.base import _CrossFieldError, _Strict, _SubFieldError
from urbannav.filters import registry as _estimators
from urbannav.sensors import catalogue as _catalogue
from urbannav.sensors import types as _sensor_types

# --------------------------------------------------------------------------- sensors


NoiseValue = float | str | list[list[float]]


class _SensorCommon(_Strict):
    """``[sensors.NAME]``: one sensor instance (Tables 1, 4-6). Omitted values come from the
    sensor catalogue (``urbannav sensors list``). Besides these common keys, each measurement
    model declares its own (``SensorModel.SCHEMA`` in ``urbannav.sensors.types``, e.g. the
    beacons of the range sensor); they are keys of this table too.

    ``noise`` / ``filter_noise`` keys: a measured state (``x_N``, ``V_T``; SI units), ``STATE_deg``
    (degrees), ``horizontal`` / ``vertical`` (GPS/LTE), a model's own noise keys; values: a
    number, a 3x3 table by [ALT][SL], or a Table A1 survey name. ``availability``: ``"all"``,
    ``"none"``, ``"alt1"``, ``"alt12"`` or a 3x3 boolean table by [ALT][SL].
    """

    type: str = Field(..., description="sensor type: " + ", ".join(_catalogue.sensor_types()))
    rate_hz: float | None = Field(None, gt=0)
    delay_s: float | None = Field(None, ge=0)
    phase_s: float = Field(0.0, ge=0)
    enabled: bool = True
    noise: dict[str, NoiseValue] = Field(default_factory=dict, description="true 1-sigma overrides")
    filter_noise: dict[str, NoiseValue] = Field(
        default_factory=dict, description="1-sigma the filter assumes (default: the true one)"
    )
    availability: str | list[list[bool]] | None = Field(
        None, description="classes with a fix: all | none | alt1 | alt12 | 3x3 table"
    )
    round_to_steps: bool = False
    gate_sigma: float | None = Field(
        None,
        gt=0,
        allow_inf_nan=False,
        description="innovation gate in standard deviations: a measurement whose normalised "
        "innovation squared exceeds gate_sigma^2 is not fused (off when unset)",
    )
    gate_probability: float | None = Field(
        None,
        gt=0,
        lt=1,
        allow_inf_nan=False,
        description="innovation gate by its false-alarm probability: not fused when the NIS "
        "exceeds the chi-square quantile of 1 - gate_probability (off when unset)",
    )

    @model_validator(mode="after")
    def _model_rules(self) -> _SensorCommon:
        """The measurement model's own rules on its keys (``SensorModel.check``); one gate."""
        if self.gate_sigma is not None and self.gate_probability is not None:
            raise _SubFieldError(
                "gate_probability",
                "give gate_sigma or gate_probability, not both",
                self.gate_probability,
            )
        problem = _sensor_types.model(_catalogue.defaults(self.type).model).check(self)
        if problem is not None:
            key, message = problem
            raise _SubFieldError(key, message, getattr(self, key, None))
        return self

    @field_validator("type")
    @classmethod
    def _known_type(cls, v: str) -> str:
        known = _catalogue.sensor_types()
        if v not in known:
            raise ValueError(f"unknown sensor type; known: {', '.join(known)}")
        return v

    @field_validator("noise", "filter_noise")
    @classmethod
    def _positive(cls, v: dict[str, NoiseValue]) -> dict[str, NoiseValue]:
        for k, x in v.items():
            vals = (
                [x]
                if isinstance(x, float | int)
                else ([y for row in x for y in row] if isinstance(x, list) else [])
            )
            for y in vals:
                if not (math.isfinite(y) and y > 0):
                    raise ValueError(f"'{k}' must be finite and positive (got {y})")
            if isinstance(x, list) and (len(x) != 3 or any(len(r) != 3 for r in x)):
                raise ValueError(f"'{k}' table must be 3x3 by [ALT][SL]")
        return v

    @field_validator("availability")
    @classmethod
    def _availability(cls, v: str | list[list[bool]] | None) -> str | list[list[bool]] | None:
        if isinstance(v, str) and v not in ("all", "none", "alt1", "alt12"):
            raise ValueError("must be 'all', 'none', 'alt1', 'alt12' or a 3x3 table")
        if isinstance(v, list) and (len(v) != 3 or any(len(r) != 3 for r in v)):
            raise ValueError("table must be 3x3 by [ALT][SL]")
        return v


SensorSection = create_model(
    "SensorSection",
    __base__=_SensorCommon,
    __doc__=_SensorCommon.__doc__,
    **_sensor_types.schema_fields(),
)


# --------------------------------------------------------------------------- filter
class _FilterCommon(_Strict):
    """``[filter]``: the estimator of Sec. III.E. Besides these common keys, each estimator's
    own options (``urbannav.filters.<kind>.Options``: e.g. the ENKF's ``particles``, the UKF's
    ``ukf_alpha``) are keys of this table; they take effect with their ``kind``."""

    kind: Literal[_estimators.kinds()] = Field(  # type: ignore[valid-type]
        "ekf", description="estimator: " + ", ".join(_estimators.kinds())
    )
    delay_compensation: bool | Literal["naive"] = Field(
        True,
        description="true: stochastic cloning; false: fuse at acquisition (no delay); "
        "'naive': fuse a delayed measurement as if current",
    )
    process_noise: float = Field(1e-4, gt=0, description="Q = process_noise * I_12 (Sec. IV.C)")
    process_noise_diag: list[float] | None = Field(None, description="12 diagonal entries of Q")
    wind: Literal["unknown", "estimate"] | None = Field(
        None,
        description="unknown (default): the wind is an unmodelled disturbance; estimate: the "
        "horizontal wind (w_N, w_E) as random-walk states augmenting the estimator",
    )
    wind_sigma0_mps: float | None = Field(
        None, gt=0, description="wind = estimate: initial 1-sigma of w_N, w_E (default 2 m/s)"
    )
    wind_process_noise: float | None = Field(
        None,
        gt=0,
        description="wind = estimate: random-walk variance per step of w_N, w_E in (m/s)^2 "
        "(default 1e-4)",
    )
    wind_process: Literal["fixed", "dryden"] = Field(
        "fixed",
        description="wind = estimate: fixed (default): the random walk of wind_process_noise; "
        "dryden: plus the random-walk equivalents of the scenario's Dryden gusts on the wind "
        "states, V_T, alpha, beta and h (urbannav.wind.field.dryden_process_noise_diag)",
    )

    @field_validator("process_noise_diag")
    @classmethod
    def _diag(cls, v: list[float] | None) -> list[float] | None:
        if v is not None:
            if len(v) != 12:
                raise ValueError(f"needs 12 entries (got {len(v)})")
            if any(not (math.isfinite(x) and x > 0) for x in v):
                raise ValueError("entries must be finite and positive")
        return v

    @model_validator(mode="after")
    def _kind_options(self) -> _FilterCommon:
        cls = _estimators.options_model(self.kind)
        try:
            cls(**{k: getattr(self, k) for k in cls.model_fields})
        except ValidationError as err:
            e = err.errors()[0]
            loc = ".".join(str(p) for p in e.get("loc", ()))
            msg = e.get("msg", "invalid").removeprefix("Value error, ")
            raise _CrossFieldError(
                f"filter.{loc}" if loc else "filter", msg, e.get("input")
            ) from None
        return self

    def options(self) -> BaseModel:
        """The options of this ``kind``'s estimator (its ``Options`` model)."""
        return _estimators.make_options(self.kind, self.model_dump())


FilterSection = create_model(
    "FilterSection",
    __base__=_FilterCommon,
    __doc__=_FilterCommon.__doc__,
    **{name: (info.annotation, info) for name, (_, info) in _estimators.option_fields().items()},
)
