"""Sensor configurations -> a static, hashable suite of sensor instances.

``SensorConfig`` is what the scenario's ``[sensors.NAME]`` table maps onto (every value that is
``None`` takes the catalogue default). ``build_suite(configs, dt_s)`` validates them, resolves
the noise (catalogue, overrides, Table A1 names), turns rates/delays into a ``Schedule`` on the
integer clock, drops disabled sensors and orders the rest canonically (by name).

Noise overrides (``noise`` and ``filter_noise``), keys:
  * a measured state name (``"h"``, ``"V_T"``, ``"psi"``), value in the state's unit (m, m/s,
    rad, rad/s); with the suffix ``_deg`` (``"psi_deg"``) the value is in deg or deg/s;
  * ``"horizontal"`` = x_N and x_E, ``"vertical"`` = h (GPS, LTE, GPS/IMU);
  * a measurement model's own keys (its module in :mod:`urbannav.sensors.types`).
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
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import chi2

from urbannav.errors import InputError
from urbannav.sensors import catalogue, noise, types
from urbannav.sensors.schedule import Schedule, from_seconds

AVAILABILITY_PRESETS: dict[str, tuple[tuple[bool, ...], ...]] = {
    "all": ((True,) * 3,) * 3,
    "none": ((False,) * 3,) * 3,
    "alt1": ((True,) * 3, (False,) * 3, (False,) * 3),
    "alt12": ((True,) * 3, (True,) * 3, (False,) * 3),
}


class SensorConfig:
    """One sensor of a scenario. ``None`` means the catalogue default.

    Common settings are attributes; a measurement model's own settings (``types.<model>.SCHEMA``,
    e.g. the camera's ``mount``, the range sensor's ``beacons``) are keyword arguments, kept in
    ``options`` and readable as attributes too (``None`` when not given)."""

    def __init__(
        self,
        name: str,
        type: str,
        rate_hz: float | None = None,
        delay_s: float | None = None,
        phase_s: float = 0.0,
        enabled: bool = True,
        noise: Mapping[str, Any] | None = None,
        filter_noise: Mapping[str, Any] | None = None,
        availability: Any = None,
        round_to_steps: bool = False,
        gate_sigma: float | None = None,
        gate_probability: float | None = None,
        **options: Any,
    ) -> None:
        known = types.all_fields()
        for key in options:
            if key not in known:
                raise InputError("unknown sensor setting", field=f"sensors.{name}.{key}")
        self.name = name
        self.type = type
        self.rate_hz = rate_hz
        self.delay_s = delay_s
        self.phase_s = phase_s
        self.enabled = enabled
        self.noise = dict(noise or {})
        self.filter_noise = dict(filter_noise or {})
        self.availability = availability
        self.round_to_steps = round_to_steps
        self.gate_sigma = gate_sigma
        self.gate_probability = gate_probability
        self.options = {k: v for k, v in options.items() if v is not None}

    def __getattr__(self, key: str) -> Any:
        if key != "options" and key in types.all_fields():
            return self.__dict__.get("options", {}).get(key)
        raise AttributeError(key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SensorConfig) and self.__dict__ == other.__dict__

    def __repr__(self) -> str:
        return f"SensorConfig({self.__dict__!r})"


@dataclass(frozen=True)
class SensorInstance:
    """One compiled sensor: static and hashable (usable as a jit static argument).

    idx: the state indices the measurement depends on (the selection H of Eq. 4 for a linear
    model); ``m`` measured components (``len(sigma_table)``);
    sigma_table / filter_sigma_table: ``(m, 3, 3)`` nested tuples, SI, ``[component][ALT-1][SL-1]``
    (ones for a model whose sigma follows from the geometry);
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
    model: str = "table"  #: measurement model (``urbannav.sensors.types``)
    extra: Any = None  #: the model's static parameters (e.g. RangeParams)
    #: the innovation gate: the NIS above which a measurement is not fused (``inf``: no gate;
    #: :func:`gate_threshold`)
    gate_nis: float = math.inf

    @property
    def m(self) -> int:
        """Number of measured components (``len(z)``)."""
        return len(self.sigma_table)

    def meas_model(self):
        """The :class:`~urbannav.filters.interface.MeasModel` of this instance."""
        return types.model(self.model).meas_model(self)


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


def build_instance(cfg: SensorConfig, dt_s: float) -> SensorInstance:
    """Compile one enabled configuration (see ``build_suite``); the measurement model of the
    type (``urbannav.sensors.types``) resolves its components and noise."""
    prefix = f"sensors.{cfg.name}"
    if cfg.type not in catalogue.sensor_types():
        raise InputError(
            f"unknown sensor type; known: {', '.join(catalogue.sensor_types())}",
            field=f"{prefix}.type",
            value=cfg.type,
        )
    d = catalogue.defaults(cfg.type)
    sm = types.model(d.model)
    for name in types.all_fields():
        if name not in sm.FIELDS and getattr(cfg, name) is not None:
            owners = [t for t in catalogue.sensor_types() if _takes(t, name)]
            raise InputError(
                f"only a {' or '.join(owners)} sensor takes this setting",
                field=f"{prefix}.{name}",
                value=getattr(cfg, name),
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
    res = sm.configure(cfg, d, float(rate), prefix)
    m = len(res.sigma_table)
    return SensorInstance(
        name=cfg.name,
        type=cfg.type,
        states=res.states,
        idx=res.idx,
        schedule=sched,
        rate_hz=float(rate),
        delay_s=float(delay),
        sigma_table=_frozen(res.sigma_table),
        filter_sigma_table=_frozen(res.filter_sigma_table),
        availability=_availability(cfg.availability, f"{prefix}.availability"),
        model=d.model,
        extra=res.extra,
        gate_nis=gate_threshold(cfg.gate_sigma, cfg.gate_probability, m, prefix),
    )


def gate_threshold(
    gate_sigma: float | None, gate_probability: float | None, m: int, prefix: str = "sensors"
) -> float:
    """The NIS threshold ``gamma`` of a sensor's innovation gate (issue 33; MODELS.md section 9):
    the measurement is not fused when ``nu^T S^-1 nu > gamma``.

    ``gate_sigma = g``: ``gamma = g^2``, i.e. the innovation's Mahalanobis distance exceeds
    ``g`` standard deviations (for a scalar measurement PX4 EKF2's innovation test ratio
    ``nu^2 / (g^2 S) > 1``; PX4's default is 5); its false-alarm probability for an ``m``-row
    measurement is ``P(chi2_m > g^2)``. ``gate_probability = alpha``: ``gamma =
    chi2.isf(alpha, m)``, so that a consistent filter rejects a fraction ``alpha`` of correct
    measurements (``m`` = the sensor's rows; for a GNSS in tight coupling, whose rows can be
    partly missing, the full ``m``: a conservative gate). Neither: ``inf`` (no gate)."""
    if gate_sigma is not None and gate_probability is not None:
        raise InputError(
            "give gate_sigma or gate_probability, not both",
            field=f"{prefix}.gate_probability",
            value=gate_probability,
        )
    if gate_sigma is not None:
        g = float(gate_sigma)
        if not (math.isfinite(g) and g > 0):
            raise InputError("must be a finite number > 0", field=f"{prefix}.gate_sigma", value=g)
        return g * g
    if gate_probability is not None:
        a = float(gate_probability)
        if not (0.0 < a < 1.0):
            raise InputError(
                "must be a probability in (0, 1)", field=f"{prefix}.gate_probability", value=a
            )
        return float(chi2.isf(a, m))
    return math.inf


def _frozen(tables) -> tuple:
    """``(m, 3, 3)`` sigma tables (arrays or nested sequences) as nested tuples of floats:
    hashable, so that the instance is a static argument."""
    return tuple(tuple(tuple(float(x) for x in row) for row in t) for t in tables)


def _takes(sensor_type: str, name: str) -> bool:
    return name in types.model(catalogue.defaults(sensor_type).model).FIELDS


def needs_city(suite: Suite) -> bool:
    """Whether some instance's model binds data from the city (:func:`resolve_suite`)."""
    return any(types.model(i.model).needs_city for i in suite)


def resolve_suite(suite: Suite, city, site=None) -> Suite:
    """Bind what the sensors' models take from the city (e.g. range beacons on its antennas).

    ``site``: where and when (:class:`urbannav.gnss.site.Site`: the city's geodetic origin,
    the scenario's UTC epoch, the clock step), for a model that needs it (GNSS: the
    satellites over the city); the models that need the city (``SensorModel.needs_city``)
    bind it in :meth:`SensorModel.resolve`, which takes both; the others are kept as they are."""
    out = []
    for inst in suite:
        m = types.model(inst.model)
        out.append(m.resolve(inst, city, site=site) if m.needs_city else inst)
    return Suite(tuple(out), suite.dt_s)


def build_suite(
    configs: Sequence[SensorConfig] | Mapping[str, Any], dt_s: float, *, city=None, site=None
) -> Suite:
    """Validate and compile sensor configurations into a ``Suite``.

    ``configs``: :class:`SensorConfig` objects, or a scenario's ``[sensors]`` mapping (name ->
    section: a pydantic model or a dict of the same keys). Disabled sensors are dropped (but
    still validated); names must be unique and non-empty; instances are ordered by name so the
    suite does not depend on the order of the file. With ``city`` (and ``site``), what the
    models take from the city is bound too (:func:`resolve_suite`).
    """
    if isinstance(configs, Mapping):
        configs = [SensorConfig(name=name, **_section_dict(s)) for name, s in configs.items()]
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
    suite = Suite(tuple(instances), float(dt_s))
    return suite if city is None else resolve_suite(suite, city, site)


def _section_dict(section: Any) -> dict[str, Any]:
    """A scenario's sensor section as keyword arguments of :class:`SensorConfig` (unset keys
    left out, so the catalogue defaults apply)."""
    if isinstance(section, Mapping):
        return {k: v for k, v in section.items() if v is not None}
    return section.model_dump(exclude_none=True)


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
