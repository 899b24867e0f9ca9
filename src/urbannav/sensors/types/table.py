"""The paper's sensors (GPS, AHRS, ADS, IMU, LTE, composites): Eq. 4 with noise by class.

``z = x[idx] + v``, ``v ~ N(0, diag(sigma^2))``: ``H`` is a selection of the measured states
(Table 1) and the sigma of each comes from a ``(3, 3)`` table by the ALT/SL class at the TRUE
position (Table 2 layout; Tables 5, 6 for GPS and LTE; constants for AHRS, ADS, IMU, Table 4,
and the composites, Table A1). Availability is the sensor's ``(3, 3)`` table (a mask).

Noise overrides (``noise`` and ``filter_noise``), keys: a measured state name (``"h"``,
``"V_T"``, ``"psi"``), value in the state's unit; with the suffix ``_deg`` in deg or deg/s;
``"horizontal"`` = x_N and x_E, ``"vertical"`` = h. Values: a number, a 3x3 nested list (rows
ALT-1..3, columns SL-1..3) or a Table A1 survey name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from urbannav.errors import InputError
from urbannav.measurement import MeasModel
from urbannav.sensors import catalogue
from urbannav.sensors.types import Resolved
from urbannav.sensors.types.base import SensorModel

ANGLE_UNITS = ("rad", "rad/s")
SCHEMA: dict[str, tuple[Any, Any]] = {}
FIELDS: tuple[str, ...] = ()


def as_table(value: Any, scale: float, field_: str) -> np.ndarray:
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


def apply_overrides(
    tables: dict[str, np.ndarray],
    states: tuple[str, ...],
    overrides: Mapping[str, Any],
    prefix: str,
    *,
    strict_positive: bool,
) -> dict[str, np.ndarray]:
    out = {k: v.copy() for k, v in tables.items()}
    for key, value in overrides.items():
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
                arr = as_table(value, math.pi / 180.0 if in_deg else 1.0, field_)
            bad = ~np.isfinite(arr) | (arr <= 0 if strict_positive else arr < 0)
            if bad.any():
                what = "positive" if strict_positive else "non-negative"
                raise InputError(f"sigma must be finite and {what}", field=field_, value=value)
            out[s] = arr
    return out


def resolve_noise(cfg, d, prefix: str) -> tuple[dict, dict]:
    """True and filter sigma tables ``{state: (3, 3)}`` of ``cfg`` over the catalogue's ``d``."""
    true = apply_overrides(d.sigma, d.states, cfg.noise, f"{prefix}.noise", strict_positive=False)
    filt = apply_overrides(
        true, d.states, cfg.filter_noise, f"{prefix}.filter_noise", strict_positive=True
    )
    return true, filt


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Resolve the class tables of a table sensor (see the module docstring)."""
    true, filt = resolve_noise(cfg, d, prefix)
    if (np.asarray([filt[s] for s in d.states]) <= 0).any():
        bad = [s for s in d.states if (filt[s] <= 0).any()]
        raise InputError(
            "the filter's sigma must be positive; set filter_noise for these states",
            field=f"{prefix}.filter_noise",
            value=bad,
        )
    return Resolved(
        d.states,
        d.idx,
        np.stack([true[s] for s in d.states]),
        np.stack([filt[s] for s in d.states]),
    )


def meas_model(inst) -> MeasModel:
    """The linear selection of Eq. 4."""
    return MeasModel(idx=tuple(inst.idx))


def ground_relative(inst) -> tuple[bool, ...]:
    """Per component: a ground-relative speed? The ``V_T`` of a sensor that also fixes the
    horizontal position (GPS, GPS/IMU: a speed from satellite fixes) is the ground speed; air
    data's ``V_T`` is air-relative (urbannav.wind.ground, docs/paper-notes.md)."""
    fixes = "x_N" in inst.states
    return tuple(fixes and s == "V_T" for s in inst.states)


class TableModel(SensorModel):
    """Eq. 4: a selection of the measured states, sigma and availability by ALT/SL class
    (the base class's :meth:`~SensorModel.sigma_valid`)."""

    configure = staticmethod(configure)
    meas_model = staticmethod(meas_model)
    ground_relative = staticmethod(ground_relative)


MODEL = TableModel()
