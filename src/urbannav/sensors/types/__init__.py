"""Sensor types: each measurement model is one :class:`~.base.SensorModel` subclass here.

A catalogue type (``[types.NAME]`` in ``catalogue.toml``) names its model with ``model = "..."``
(default ``"table"``); :data:`MODELS` maps that name to the model's instance, and
:func:`model` returns it. Adding a model is one module with one subclass of
:class:`~urbannav.sensors.types.base.SensorModel` (``configure``, ``meas_model``,
``sigma_valid``; the optional hooks have defaults: ``check``, ``resolve``,
``has_own_acquisition``/``measure``/``measure_diagnostics``, ``traced_options``/``structure``,
``diagnostic_names``/``diagnostics``, ``ground_relative``) plus one line of :data:`MODELS`.

Models: ``table`` (Eq. 4 selection, noise by class: Tables 4-6, A1), ``optical_flow``
(vision, Eqs. 5-6), ``range`` (ranges to fixed beacons, nonlinear), ``gnss`` (satellites,
buildings, the receiver's fix or pseudoranges; issue 13), ``otdoa`` (LTE: Table 6 or OTDOA
from the city's towers), ``gnss_velocity`` (the ground velocity from Doppler range rates over
the gnss type's sky; issue 32).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from urbannav.sensors.types.base import SensorModel

#: model name -> ``"module:ATTRIBUTE"`` of its :class:`SensorModel` instance (imported on first
#: use: the GNSS model's dependencies are heavy), or the instance itself
MODELS: dict[str, Any] = {
    "table": "urbannav.sensors.types.table:MODEL",
    "optical_flow": "urbannav.sensors.types.vision:MODEL",
    "range": "urbannav.sensors.types.range:MODEL",
    "gnss": "urbannav.sensors.types.gnss:MODEL",
    "otdoa": "urbannav.sensors.types.lte_otdoa:MODEL",
    "baro": "urbannav.sensors.types.baro:MODEL",
    "magnetometer": "urbannav.sensors.types.magnetometer:MODEL",
    "gnss_velocity": "urbannav.sensors.types.gnss_velocity:MODEL",
    "inertial": "urbannav.sensors.types.inertial:MODEL",
}


class Resolved(NamedTuple):
    """What ``configure`` returns: measured ``states`` (names the components depend on),
    ``idx`` (their indices in Eq. 1), ``m`` components, true and filter 1-sigma tables
    ``(m, 3, 3)`` (arrays or nested tuples; the suite keeps them as nested tuples), and the
    model's static ``extra`` parameters."""

    states: tuple[str, ...]
    idx: tuple[int, ...]
    sigma_table: tuple
    filter_sigma_table: tuple
    extra: Any = None


def model(name: str) -> SensorModel:
    """The :class:`~urbannav.sensors.types.base.SensorModel` registered as ``name`` (KeyError
    for an unknown one: the catalogue is checked by the tests)."""
    entry = MODELS[name]
    if isinstance(entry, str):
        mod, _, attr = entry.partition(":")
        return getattr(importlib.import_module(mod), attr)
    return entry


def schema_fields() -> dict[str, tuple[Any, Any]]:
    """Every model's scenario keys, ``name -> (annotation, FieldInfo)`` (names are unique)."""
    out: dict[str, tuple[Any, Any]] = {}
    for name in MODELS:
        for key, spec in model(name).SCHEMA.items():
            if key in out:
                raise RuntimeError(f"sensor setting {key!r} of model {name} is declared twice")
            out[key] = spec
    return out


def all_fields() -> tuple[str, ...]:
    """Every model-specific ``[sensors.NAME]`` key."""
    out: list[str] = []
    for name in MODELS:
        out.extend(f for f in model(name).FIELDS if f not in out)
    return tuple(out)


def nested(arrs) -> tuple:
    """A list of ``(3, 3)`` arrays as nested tuples of floats (hashable, static)."""
    return tuple(tuple(tuple(float(x) for x in row) for row in a) for a in arrs)
