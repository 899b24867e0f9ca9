"""Sensor configurations -> a static, hashable suite of sensor instances.

``SensorConfig`` is what the scenario's ``[sensors.NAME]`` table maps onto (every value that is
``None`` takes the catalogue default). ``build_suite(configs, dt_s)`` validates them, resolves
the noise (catalogue, overrides, Table A1 names), turns rates/delays into a ``Schedule`` on the
integer clock, drops disabled sensors and orders the rest canonically (by name).

Noise overrides (``noise`` and ``filter_noise``), keys:
  * a measured state name (``"h"``, ``"V_T"``, ``"psi"``), value in the state's unit (m, m/s,
    rad, rad/s); with the suffix ``_deg`` (``"psi_deg"``) the value is in deg or deg/s;
  * ``"horizontal"`` = x_N and x_E, ``"vertical"`` = h (GPS, LTE, GPS/IMU);
  * vision: ``"pixel_sigma"`` (px/frame, Eq. 6).
  Values: a number (the same sigma in every ALT/SL class), a 3x3 nested list (rows ALT-1..3,
  columns SL-1..3, Table 2 layout) or a Table A1 survey name (``catalogue.survey()``).
  ``filter_noise`` is applied on top of the resolved TRUE noise: by default the filter assumes
  the true R.

Availability (``availability``): ``None``/``"all"`` (a fix in every class, the default),
``"none"``, ``"alt1"`` (only above every building), ``"alt12"`` (not below the shortest
building), or a 3x3 nested list of booleans ``[ALT-1][SL-1]``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.sensors import catalogue, noise
from urbannav.sensors.models import NoiseParams
from urbannav.sensors.schedule import Schedule, from_seconds

ANGLE_UNITS = ("rad", "rad/s")

AVAILABILITY_PRESETS: dict[str, tuple[tuple[bool, ...], ...]] = {
    "all": ((True,) * 3,) * 3,
    "none": ((False,) * 3,) * 3,
    "alt1": ((True,) * 3, (False,) * 3, (False,) * 3),
    "alt12": ((True,) * 3, (True,) * 3, (False,) * 3),
}


@dataclass(frozen=True)
class SensorConfig:
    """One sensor of a scenario. ``None`` means the catalogue default."""

    name: str
    type: str
    rate_hz: float | None = None
    delay_s: float | None = None
    phase_s: float = 0.0
    enabled: bool = True
    noise: Mapping[str, Any] = field(default_factory=dict)
    filter_noise: Mapping[str, Any] = field(default_factory=dict)
    availability: Any = None
    round_to_steps: bool = False
    # vision only (Eqs. 5-6)
    mount: str | None = None  #: "left" | "right"
    max_range_m: float | None = None
    in_intersection: str | None = None  #: "keep" | "drop"
    pixel_sigma: float | None = None  #: px/frame
    focal_length_mm: float | None = None
    pixel_pitch_um: float | None = None
    resolution_px: int | None = None
    frame_rate_hz: float | None = None  #: FR of Eq. 6; defaults to the instance's rate_hz


@dataclass(frozen=True)
class VisionParams:
    """Static optical-flow parameters of one camera (Eqs. 5-6)."""

    mount: str
    max_range_m: float
    drop_in_intersection: bool
    pixel_sigma: float
    filter_pixel_sigma: float
    focal_length_mm: float
    pixel_pitch_um: float
    resolution_px: int
    frame_rate_hz: float

    @property
    def flow_scale(self) -> float:
        """FR * pixel_pitch / f (1/s): sigma_OF = pixel_sigma * flow_scale * L (Eqs. 5-6)."""
        return self.frame_rate_hz * self.pixel_pitch_um * 1e-6 / (self.focal_length_mm * 1e-3)


@dataclass(frozen=True)
class SensorInstance:
    """One compiled sensor: static and hashable (usable as a jit static argument).

    idx: measured state indices (the selection H of Eq. 4), ``m = len(idx)``;
    sigma_table / filter_sigma_table: ``(m, 3, 3)`` nested tuples, SI, ``[state][ALT-1][SL-1]``
    (a ``(1, 3, 3)`` table of ones for vision, whose sigma follows Eqs. 5-6);
    availability: ``(3, 3)`` bools.
    """

    name: str
    type: str
    states: tuple[str, ...]
    idx: tuple[int, ...]
    schedule: Schedule
    rate_hz: float
    delay_s: float
    sigma_table: tuple[tuple[tuple[float, ...], ...], ...]
    filter_sigma_table: tuple[tuple[tuple[float, ...], ...], ...]
    availability: tuple[tuple[bool, ...], ...]
    vision: VisionParams | None = None

    @property
    def m(self) -> int:
        return len(self.idx)

    def params(self, dtype=None, *, filter: bool = False) -> NoiseParams:
        """Noise parameters as arrays of ``dtype`` (true ones, or the filter's if ``filter``)."""
        dtype = jnp.result_type(float) if dtype is None else dtype
        table = self.filter_sigma_table if filter else self.sigma_table
        v = self.vision
        px = 0.0 if v is None else (v.filter_pixel_sigma if filter else v.pixel_sigma)
        return NoiseParams(
            sigma_table=jnp.asarray(np.asarray(table, dtype=float), dtype),
            available=jnp.asarray(np.asarray(self.availability, dtype=bool)),
            pixel_sigma=jnp.asarray(px, dtype),
            flow_scale=jnp.asarray(0.0 if v is None else v.flow_scale, dtype),
            max_range_m=jnp.asarray(math.inf if v is None else v.max_range_m, dtype),
        )


@dataclass(frozen=True)
class Suite:
    """The enabled sensor instances in canonical (name) order, and the clock step."""

    instances: tuple[SensorInstance, ...]
    dt_s: float

    def __iter__(self) -> Iterator[SensorInstance]:
        return iter(self.instances)

    def __len__(self) -> int:
        return len(self.instances)

    def __getitem__(self, key: int | str) -> SensorInstance:
        if isinstance(key, str):
            for inst in self.instances:
                if inst.name == key:
                    return inst
            raise KeyError(key)
        return self.instances[key]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.instances)


# ----------------------------------------------------------------------------------------
# resolution helpers (set-up only)
# ----------------------------------------------------------------------------------------


def _as_table(value: Any, scale: float, field_: str) -> np.ndarray:
    """A number or a 3x3 nested list -> (3, 3) float array times ``scale``."""
    if isinstance(value, bool):
        raise InputError("sigma must be a number or a 3x3 table", field=field_, value=value)
    if isinstance(value, int | float):
        arr = np.full((3, 3), float(value))
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                "sigma must be a number, a 3x3 table or a Table A1 name", field=field_, value=value
            ) from None
        if arr.shape != (3, 3):
            raise InputError(
                "sigma table must be 3x3 (rows ALT-1..3, columns SL-1..3)",
                field=field_,
                value=value,
            )
    return arr * scale


def _apply_overrides(
    tables: dict[str, np.ndarray],
    states: tuple[str, ...],
    overrides: Mapping[str, Any],
    prefix: str,
    *,
    strict_positive: bool,
) -> dict[str, np.ndarray]:
    out = {k: v.copy() for k, v in tables.items()}
    for key, value in overrides.items():
        if key == "pixel_sigma":
            continue  # vision, handled by the caller
        field_ = f"{prefix}.{key}"
        base, in_deg = (key[:-4], True) if key.endswith("_deg") else (key, False)
        if base == "horizontal":
            targets = [s for s in ("x_N", "x_E") if s in states]
        elif base == "vertical":
            targets = [s for s in ("h",) if s in states]
        else:
            targets = [base] if base in states and base in tables else []
        if not targets:
            known = ", ".join(s for s in states if s in tables)
            raise InputError(
                f"not a noise of this sensor (measured states with a noise: {known})",
                field=field_,
                value=value,
            )
        for s in targets:
            unit = catalogue.STATE_UNIT[s]
            if in_deg and unit not in ANGLE_UNITS:
                raise InputError(f"{s} is not an angle or rate", field=field_, value=value)
            if isinstance(value, str):
                arr = np.full((3, 3), catalogue.survey_value(value, s))
            else:
                arr = _as_table(value, math.pi / 180.0 if in_deg else 1.0, field_)
            bad = ~np.isfinite(arr) | (arr <= 0 if strict_positive else arr < 0)
            if bad.any():
                what = "positive" if strict_positive else "non-negative"
                raise InputError(f"sigma must be finite and {what}", field=field_, value=value)
            out[s] = arr
    return out


def _availability(value: Any, field_: str) -> tuple[tuple[bool, ...], ...]:
    if value is None:
        return AVAILABILITY_PRESETS["all"]
    if isinstance(value, str):
        if value not in AVAILABILITY_PRESETS:
            raise InputError(
                f"unknown availability preset; known: {', '.join(AVAILABILITY_PRESETS)} "
                "or a 3x3 table of booleans",
                field=field_,
                value=value,
            )
        return AVAILABILITY_PRESETS[value]
    try:
        rows = [list(r) for r in value]
    except TypeError:
        raise InputError(
            "availability must be a preset or a 3x3 table", field=field_, value=value
        ) from None
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise InputError(
            "availability table must be 3x3 (rows ALT-1..3, columns SL-1..3)",
            field=field_,
            value=value,
        )
    if any(not isinstance(b, bool | np.bool_) for r in rows for b in r):
        raise InputError("availability entries must be true/false", field=field_, value=value)
    return tuple(tuple(bool(b) for b in r) for r in rows)


def _positive(value: Any, field_: str, *, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=field_, value=value) from None
    if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
        raise InputError("must be a positive number", field=field_, value=value)
    return v


_VISION_FIELDS = (
    "mount",
    "max_range_m",
    "in_intersection",
    "pixel_sigma",
    "focal_length_mm",
    "pixel_pitch_um",
    "resolution_px",
    "frame_rate_hz",
)


def _vision(cfg: SensorConfig, rate_hz: float, prefix: str) -> VisionParams:
    cam = catalogue.camera()
    if cfg.mount not in ("left", "right"):
        raise InputError(
            'a vision sensor needs mount = "left" or "right"',
            field=f"{prefix}.mount",
            value=cfg.mount,
        )
    policy = cam.in_intersection if cfg.in_intersection is None else cfg.in_intersection
    if policy not in ("keep", "drop"):
        raise InputError(
            'must be "keep" or "drop"', field=f"{prefix}.in_intersection", value=policy
        )

    def pick(name: str, default: float, *, allow_inf: bool = False) -> float:
        v = getattr(cfg, name)
        return _positive(default if v is None else v, f"{prefix}.{name}", allow_inf=allow_inf)

    px = pick("pixel_sigma", cam.pixel_sigma)
    if "pixel_sigma" in cfg.noise:
        px = _positive(cfg.noise["pixel_sigma"], f"{prefix}.noise.pixel_sigma")
    fpx = px
    if "pixel_sigma" in cfg.filter_noise:
        fpx = _positive(cfg.filter_noise["pixel_sigma"], f"{prefix}.filter_noise.pixel_sigma")
    res = pick("resolution_px", cam.resolution_px)
    if res != int(res):
        raise InputError("must be a whole number", field=f"{prefix}.resolution_px", value=res)
    return VisionParams(
        mount=cfg.mount,
        max_range_m=pick("max_range_m", cam.max_range_m, allow_inf=True),
        drop_in_intersection=policy == "drop",
        pixel_sigma=px,
        filter_pixel_sigma=fpx,
        focal_length_mm=pick("focal_length_mm", cam.focal_length_mm),
        pixel_pitch_um=pick("pixel_pitch_um", cam.pixel_pitch_um),
        resolution_px=int(res),
        frame_rate_hz=pick("frame_rate_hz", rate_hz),
    )


def _nested(arrs: list[np.ndarray]) -> tuple[tuple[tuple[float, ...], ...], ...]:
    return tuple(tuple(tuple(float(x) for x in row) for row in a) for a in arrs)


def build_instance(cfg: SensorConfig, dt_s: float) -> SensorInstance:
    """Compile one enabled configuration (see ``build_suite``)."""
    prefix = f"sensors.{cfg.name}"
    if cfg.type not in catalogue.sensor_types():
        raise InputError(
            f"unknown sensor type; known: {', '.join(catalogue.sensor_types())}",
            field=f"{prefix}.type",
            value=cfg.type,
        )
    d = catalogue.defaults(cfg.type)
    if cfg.type != "vision":
        for name in _VISION_FIELDS:
            if getattr(cfg, name) is not None:
                raise InputError(
                    "only a vision sensor takes this setting",
                    field=f"{prefix}.{name}",
                    value=getattr(cfg, name),
                )
        for which in ("noise", "filter_noise"):
            if "pixel_sigma" in getattr(cfg, which):
                raise InputError(
                    "only a vision sensor takes pixel_sigma", field=f"{prefix}.{which}.pixel_sigma"
                )
    rate = d.rate_hz if cfg.rate_hz is None else cfg.rate_hz
    delay = d.delay_s if cfg.delay_s is None else cfg.delay_s
    sched = from_seconds(
        rate_hz=rate,
        delay_s=delay,
        phase_s=cfg.phase_s,
        dt_s=dt_s,
        round_to_steps=cfg.round_to_steps,
        field_prefix=prefix,
    )
    true = _apply_overrides(d.sigma, d.states, cfg.noise, f"{prefix}.noise", strict_positive=False)
    filt = _apply_overrides(
        true, d.states, cfg.filter_noise, f"{prefix}.filter_noise", strict_positive=True
    )
    vision = None
    if cfg.type == "vision":
        vision = _vision(cfg, float(rate), prefix)
        true_t = filt_t = [np.ones((3, 3))]
    else:
        if (np.asarray([filt[s] for s in d.states]) <= 0).any():
            bad = [s for s in d.states if (filt[s] <= 0).any()]
            raise InputError(
                "the filter's sigma must be positive; set filter_noise for these states",
                field=f"{prefix}.filter_noise",
                value=bad,
            )
        true_t = [true[s] for s in d.states]
        filt_t = [filt[s] for s in d.states]
    return SensorInstance(
        name=cfg.name,
        type=cfg.type,
        states=d.states,
        idx=d.idx,
        schedule=sched,
        rate_hz=float(rate),
        delay_s=float(delay),
        sigma_table=_nested(true_t),
        filter_sigma_table=_nested(filt_t),
        availability=_availability(cfg.availability, f"{prefix}.availability"),
        vision=vision,
    )


def build_suite(configs: Sequence[SensorConfig], dt_s: float) -> Suite:
    """Validate and compile sensor configurations into a ``Suite``.

    Disabled sensors are dropped (but still validated); names must be unique and non-empty;
    instances are ordered by name so the suite does not depend on the order of the file.
    """
    seen: dict[str, int] = {}
    hashes: dict[int, str] = {}
    instances = []
    for cfg in configs:
        if not isinstance(cfg.name, str) or not cfg.name:
            raise InputError("a sensor needs a non-empty name", field="sensors", value=cfg.name)
        if cfg.name in seen:
            raise InputError("duplicate sensor name", field=f"sensors.{cfg.name}", value=cfg.name)
        seen[cfg.name] = 1
        h = noise.name_hash(cfg.name)
        if h in hashes:
            raise InputError(
                f"sensor name collides with {hashes[h]!r} in the noise-stream hash; rename it",
                field=f"sensors.{cfg.name}",
                value=cfg.name,
            )
        hashes[h] = cfg.name
        inst = build_instance(cfg, dt_s)
        if cfg.enabled:
            instances.append(inst)
    instances.sort(key=lambda i: i.name)
    return Suite(tuple(instances), float(dt_s))


def paper_suite(test: int, *, delay: bool = True) -> list[SensorConfig]:
    """Sensor configurations of the paper's Table 3 test ``test`` (1..6), catalogue defaults.

    ``delay=False`` sets every delay to 0 (the paper's "no delay" runs, Sec. IV.A).
    """
    base = {
        1: ["ahrs", "ads", "gps"],
        2: ["ahrs", "imu", "ads", "gps", "lte"],
        3: ["ahrs", "imu", "ads", "gps", "lte", "vision"],
        4: ["ahrs", "imu", "ads", "lte", "vision"],
        5: ["ahrs", "imu", "ads", "gps", "lte", "vision"],
        6: ["ahrs", "imu", "ads", "gps", "lte", "vision"],
    }
    if test not in base:
        raise InputError("the paper's tests are 1..6 (Table 3)", field="test", value=test)
    d0 = None if delay else 0.0
    out: list[SensorConfig] = []
    for t in base[test]:
        if t == "vision":
            for mount in ("left", "right"):
                out.append(SensorConfig(name=f"vision_{mount}", type=t, mount=mount, delay_s=d0))
        else:
            out.append(SensorConfig(name=t, type=t, delay_s=d0))
    return out
