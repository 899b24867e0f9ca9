"""The scenario (one row of Table 3): its sections together, the cross-field rules, loading and
dumping as TOML."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from urbannav.config.air import WindSection
from urbannav.config.base import STEP_TOLERANCE, _CrossFieldError, _Strict, _SubFieldError
from urbannav.config.places import CitySection, GuidanceSection, VehicleSection
from urbannav.config.sensing import FilterSection, SensorSection
from urbannav.config.toml_text import apply_sets, dumps_toml, read_toml
from urbannav.errors import InputError
from urbannav.gnss.frames import parse_epoch


# --------------------------------------------------------------------------- montecarlo, output
class MonteCarloSection(_Strict):
    """``[montecarlo]``: Table 7 (500 runs, 20 s, dt 0.01 s)."""

    runs: int = Field(500, ge=1)
    seed: int = Field(0, ge=0)
    #: None only for a route scenario that does not give it, until the set-up layer gives it
    #: the route's flight time (:func:`urbannav.sim.world.prepare`)
    duration_s: float | None = Field(20.0, gt=0)
    dt_s: float = Field(0.01, gt=0, le=1.0)
    chunk_runs: int = Field(50, ge=1, description="runs per jitted chunk (memory)")
    precision: Literal["float32", "float64"] = "float32"
    epoch: str = Field(
        "2024-06-01T12:00:00Z",
        description="UTC time of t = 0 (ISO 8601), for the satellites of GNSS sensors",
    )

    @field_validator("epoch", mode="before")
    @classmethod
    def _epoch(cls, v: Any) -> str:
        try:
            t = parse_epoch(v, field="montecarlo.epoch")
        except InputError as ex:
            raise ValueError(ex.message) from None
        return t.isoformat().replace("+00:00", "Z")

    @model_validator(mode="after")
    def _whole_steps(self) -> MonteCarloSection:
        if self.duration_s is None:
            return self
        n = self.duration_s / self.dt_s
        if abs(n - round(n)) > STEP_TOLERANCE * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"duration_s must be a whole number of dt_s steps (duration_s/dt_s = {n:.6g})"
            )
        return self

    @property
    def n_steps(self) -> int:
        if self.duration_s is None:
            raise InputError(
                "a route without duration_s gets its flight time when the scenario is set up "
                "(urbannav.sim.world.prepare), not before",
                field="montecarlo.duration_s",
            )
        return int(round(self.duration_s / self.dt_s))


class OutputSection(_Strict):
    """``[output]``: what is recorded."""

    record_every_steps: int = Field(10, ge=1, description="recording grid, in steps")
    save_truth: bool = True
    save_estimate: bool = True


class Scenario(_Strict):
    """A whole study (one row of Table 3)."""

    name: str = ""
    description: str = ""
    city: CitySection
    vehicle: VehicleSection = Field(default_factory=VehicleSection)
    guidance: GuidanceSection
    sensors: dict[str, SensorSection] = Field(default_factory=dict)
    filter: FilterSection = Field(default_factory=FilterSection)
    montecarlo: MonteCarloSection = Field(default_factory=MonteCarloSection)
    output: OutputSection = Field(default_factory=OutputSection)
    wind: WindSection | None = Field(None, description="the air (absent: still air)")

    @field_validator("sensors")
    @classmethod
    def _names(cls, v: dict[str, SensorSection]) -> dict[str, SensorSection]:
        for name in v:
            if not name.replace("_", "").replace("-", "").isalnum():
                raise ValueError(f"sensor name '{name}' must be letters, digits, '_' or '-'")
        return v

    @model_validator(mode="after")
    def _cross(self) -> Scenario:
        if self.wind is not None:
            w = self.wind
            n, e = w.base_ne()
            speed = math.hypot(n, e)
            if w.roughness_m is not None:  # the log law at the flight altitude
                z0 = w.roughness_m
                h = max(self.guidance.alt_m, z0)
                speed *= math.log(h / z0) / math.log(w.ref_height_m / z0)
            if speed >= self.guidance.airspeed_mps:
                key = "vector_mps" if w.vector_mps is not None else "speed_mps"
                raise _CrossFieldError(
                    f"wind.{key}",
                    f"steady wind of {speed:.3g} m/s at the flight altitude is not below the "
                    f"commanded airspeed guidance.airspeed_mps = {self.guidance.airspeed_mps}",
                    w.vector_mps if w.vector_mps is not None else w.speed_mps,
                )
        dt = self.montecarlo.dt_s
        for name, s in self.sensors.items():
            if s.round_to_steps:
                continue
            for key in ("rate_hz", "delay_s", "phase_s"):
                val = getattr(s, key)
                if val is None or (key != "rate_hz" and val == 0):
                    continue
                steps = (1.0 / val) / dt if key == "rate_hz" else val / dt
                # 6.67 Hz is the paper's 0.15 s period: accept 1/6.67 = 0.14993 s at 0.01 s.
                tol = 0.01 if key == "rate_hz" else STEP_TOLERANCE * max(1.0, steps)
                if key == "rate_hz" and steps < 1.0 - tol:
                    raise _CrossFieldError(
                        f"sensors.{name}.{key}",
                        f"is faster than the clock (1/dt_s = {1.0 / dt:g} Hz): set a smaller "
                        "montecarlo.dt_s",
                        val,
                    )
                if abs(steps - round(steps)) > tol or round(steps) < 1:
                    raise _CrossFieldError(
                        f"sensors.{name}.{key}",
                        f"is not a whole number of dt_s = {dt} steps ({steps:.6g} steps);"
                        " set round_to_steps = true to round",
                        val,
                    )
        return self

    @property
    def n_steps(self) -> int:
        return self.montecarlo.n_steps

    @property
    def duration_unset(self) -> bool:
        """A route (``guidance.profile = "route"``) that does not give ``montecarlo.duration_s``:
        the set-up layer gives it the route's flight time (:func:`urbannav.sim.world.prepare`;
        that needs the city, which validation never builds)."""
        mc = self.montecarlo
        return self.guidance.profile == "route" and (
            mc.duration_s is None or "duration_s" not in mc.model_fields_set
        )


# --------------------------------------------------------------------------- loading
def _format_validation_error(err: ValidationError, file: str) -> InputError:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first.get("loc", ()))
    ctx = first.get("ctx") or {}
    inner = ctx.get("error")
    if isinstance(inner, _CrossFieldError):
        return InputError(inner.message, field=inner.field, file=file, value=inner.value)
    if isinstance(inner, _SubFieldError):
        return InputError(inner.message, field=f"{loc}.{inner.key}", file=file, value=inner.value)
    msg = first.get("msg", "invalid")
    msg = msg.removeprefix("Value error, ")
    if first.get("type") == "extra_forbidden":
        msg = "unknown key"
    kwargs: dict[str, Any] = {}
    if "input" in first and first.get("type") not in ("missing",):
        value = first["input"]
        if not isinstance(value, dict):
            kwargs["value"] = value
    return InputError(msg, field=loc, file=file, **kwargs)


def scenario_from_dict(data: Mapping[str, Any], *, file: str = "") -> Scenario:
    """Validate a plain mapping (the parsed TOML) into a :class:`Scenario` (the schema and the
    cross-field rules only: no city is built, no route planned).

    A route (``guidance.profile = "route"``) without ``montecarlo.duration_s`` keeps it
    ``None`` (:attr:`Scenario.duration_unset`): the set-up layer gives it the route's flight time
    (:func:`urbannav.sim.world.prepare`), which needs the city."""
    try:
        s = Scenario.model_validate(data)
    except ValidationError as err:
        raise _format_validation_error(err, file) from None
    if s.duration_unset and s.montecarlo.duration_s is not None:
        s = s.model_copy(
            update={"montecarlo": s.montecarlo.model_copy(update={"duration_s": None})}
        )
    return s


def load_scenario(path: str | Path, sets: Iterable[str] = ()) -> Scenario:
    """Read, override (``--set``) and validate a scenario file."""
    data = read_toml(path)
    sets = list(sets)
    if sets:
        data = apply_sets(data, sets)
    return scenario_from_dict(data, file=str(path))


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as plain data (``None`` fields omitted)."""
    return s.model_dump(mode="json", exclude_none=True, by_alias=True)


def dump_scenario(s: Scenario) -> str:
    """The fully resolved scenario as TOML text; ``load`` of it gives an equal scenario."""
    return dumps_toml(scenario_to_dict(s))


def json_schema() -> dict[str, Any]:
    """The JSON schema of the scenario language (``urbannav schema``)."""
    return Scenario.model_json_schema()
