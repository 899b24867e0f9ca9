"""Sensor types: each measurement model is one module here plus its catalogue entry.

A catalogue type (``[types.NAME]`` in ``catalogue.toml``) names its model with ``model = "..."``
(default ``"table"``); the model's module provides

* ``SCHEMA``: the ``[sensors.NAME]`` keys only this model takes, ``name -> (type, pydantic
  Field)`` (the scenario schema collects them; other models refuse them); ``FIELDS`` their names;
* ``configure(cfg, defaults, rate_hz, prefix) -> Resolved``: set-up (NumPy), the measured
  components and their true and filter noise tables ``(m, 3, 3)`` by [ALT-1, SL-1], plus the
  model's own static parameters (``extra``, hashable);
* ``meas_model(inst) -> MeasModel``: the measurement function, ``z = h(x) + v`` (a linear
  selection ``idx`` or a nonlinear ``h(x, aux)``; :mod:`urbannav.filters.interface`);
* ``sigma_valid(inst, env, p, dtype) -> (sigma (m,), valid ())``: the 1-sigma and availability
  at the true position (``p``: :class:`~urbannav.sensors.models.NoiseParams`);
* optionally ``resolve(inst, city[, site]) -> inst``: bind what needs the city (e.g. beacons on
  the city's antennas; with a ``site`` argument also where and when, :mod:`urbannav.gnss.site`);
* optionally ``measure(inst, x_true, env, key, k, dtype, params, filter_params) -> (z,
  filter_sigma, valid, aux)``: the model's own acquisition at step ``k`` instead of Eq. 4's
  ``h(x_true) + sigma N(0, I)`` (``aux``: a pytree stored with the measurement and given to
  ``h(x, aux)``; ``params``/``filter_params``: the traced
  :class:`~urbannav.sensors.noise_params.NoiseParams`, whose class availability ``available``
  it must honour; :func:`urbannav.sensors.models.acquire`); returning ``None`` selects the
  standard path for that instance; ``measure_diagnostics`` (same arguments) gives the
  acquisition and its diagnostics from one evaluation;
* optionally ``traced_options(inst, dtype, filter) -> pytree`` (``NoiseParams.options``) and
  ``structure(inst) -> inst``: settings the model reads as traced engine inputs, and the
  instance with them taken out of the compiled structure (``urbannav.sim.runners``), so that a
  study over them compiles one program (GNSS: NLOS option, coupling, mask, sigma(el));
* optionally ``diagnostic_names(inst) -> tuple`` and ``diagnostics(inst, x_true, env, k, dtype,
  params) -> tuple``: values recorded per step on the recording grid (``<sensor>_<name>`` in
  results).

Models: ``table`` (Eq. 4 selection, noise by class: Tables 4-6, A1), ``optical_flow``
(vision, Eqs. 5-6), ``range`` (ranges to fixed beacons, nonlinear), ``gnss`` (satellites,
buildings, the receiver's fix or pseudoranges; issue 13).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any, NamedTuple

#: model name -> module (one line per measurement model)
MODELS: dict[str, str] = {
    "table": "urbannav.sensors.types.table",
    "optical_flow": "urbannav.sensors.types.vision",
    "range": "urbannav.sensors.types.range",
    "gnss": "urbannav.sensors.types.gnss",
    "otdoa": "urbannav.sensors.types.lte_otdoa",
}


class Resolved(NamedTuple):
    """What ``configure`` returns: measured ``states`` (names the components depend on),
    ``idx`` (their indices in Eq. 1), ``m`` components, true and filter 1-sigma tables as
    nested tuples ``(m, 3, 3)``, and the model's static ``extra`` parameters."""

    states: tuple[str, ...]
    idx: tuple[int, ...]
    sigma_table: tuple
    filter_sigma_table: tuple
    extra: Any = None


def module(model: str) -> ModuleType:
    """The module of measurement model ``model`` (KeyError for an unknown one: the catalogue is
    checked by the tests)."""
    return importlib.import_module(MODELS[model])


def schema_fields() -> dict[str, tuple[Any, Any]]:
    """Every model's scenario keys, ``name -> (annotation, FieldInfo)`` (names are unique)."""
    out: dict[str, tuple[Any, Any]] = {}
    for name in MODELS:
        for key, spec in module(name).SCHEMA.items():
            if key in out:
                raise RuntimeError(f"sensor setting {key!r} of model {name} is declared twice")
            out[key] = spec
    return out


def all_fields() -> tuple[str, ...]:
    """Every model-specific ``[sensors.NAME]`` key."""
    out: list[str] = []
    for name in MODELS:
        out.extend(f for f in module(name).FIELDS if f not in out)
    return tuple(out)


def nested(arrs) -> tuple:
    """A list of ``(3, 3)`` arrays as nested tuples of floats (hashable, static)."""
    return tuple(tuple(tuple(float(x) for x in row) for row in a) for a in arrs)
