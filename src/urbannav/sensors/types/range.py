"""Ranges to fixed radio beacons: a nonlinear measurement model (not in the paper).

For beacons ``b_j = (N_j, E_j, U_j)`` (m; ``U`` up, like the state's ``h``) the sensor measures

    z_j = || p - b_j || + v_j,   p = (x_N, x_E, h),   v_j ~ N(0, sigma_r^2),   j = 1..n_b

(``m = n_b`` components), e.g. UWB or DME-style two-way ranging. ``H = dh/dx`` has rows
``(p - b_j)ᵀ / ||p - b_j||`` in the position columns: the EKF linearises it with ``jacfwd``, the
ENKF applies ``h`` member by member and the UKF through its sigma points.

Scenario keys: ``beacons`` = a list of ``[x_N, x_E, h]`` (m) or ``"city"`` (the top of every
antenna mast of the city, e.g. the realistic preset's); ``noise.range`` / ``filter_noise.range``
the 1-sigma in m (default from the catalogue); ``availability`` as every sensor (by class).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated, Any

import jax.numpy as jnp
import numpy as np
from pydantic import BeforeValidator, Field

from urbannav.errors import InputError
from urbannav.measurement import MeasModel
from urbannav.sensors.types import Resolved, nested
from urbannav.sensors.types.base import SensorModel
from urbannav.states import STATE_INDEX


def _schema_beacons(v: Any) -> Any:
    """Scenario-level check of ``beacons`` (shape, numbers, finite)."""
    if v is None or isinstance(v, str):
        if isinstance(v, str) and v != "city":
            raise ValueError('must be a list of [x_N, x_E, h] (m) or "city"')
        return v
    ok = isinstance(v, list) and len(v) > 0
    ok = ok and all(isinstance(r, list) and len(r) == 3 for r in v)
    ok = ok and all(isinstance(c, int | float) and not isinstance(c, bool) for r in v for c in r)
    if not ok:
        raise ValueError("must be a non-empty list of [x_N, x_E, h] (m)")
    if not all(math.isfinite(c) for r in v for c in r):
        raise ValueError("beacon positions must be finite")
    return v


#: the range sensor's scenario keys
SCHEMA: dict[str, tuple[Any, Any]] = {
    "beacons": (
        Annotated[Any, BeforeValidator(_schema_beacons)],
        Field(None, description='range: beacon positions [[x_N, x_E, h], ...] in m, or "city"'),
    ),
}
FIELDS: tuple[str, ...] = tuple(SCHEMA)
STATES = ("x_N", "x_E", "h")


@dataclass(frozen=True)
class RangeParams:
    """``beacons``: ``((N, E, U), ...)`` in m, or ``"city"`` until :func:`resolve` binds it."""

    beacons: tuple[tuple[float, float, float], ...] | str


def _sigma(value: Any, field_: str, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError("the range sigma must be a number (m)", field=field_, value=value)
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        what = "positive" if positive else "non-negative"
        raise InputError(f"the range sigma must be finite and {what}", field=field_, value=value)
    return v


def _beacons(value: Any, field_: str) -> tuple[tuple[float, float, float], ...] | str:
    if value is None:
        raise InputError(
            'a range sensor needs beacons: a list of [x_N, x_E, h] in m, or "city"',
            field=field_,
        )
    if isinstance(value, str):
        if value != "city":
            raise InputError(
                'beacons must be a list of [x_N, x_E, h] or "city"', field=field_, value=value
            )
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            "beacons must be a list of [x_N, x_E, h] (m)", field=field_, value=value
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise InputError(
            "beacons must be a non-empty list of [x_N, x_E, h] (m)", field=field_, value=value
        )
    if not np.all(np.isfinite(arr)):
        raise InputError("beacon positions must be finite", field=field_, value=value)
    return tuple(tuple(float(c) for c in row) for row in arr)


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Beacons and the range sigma; the tables are constant over the classes."""
    for which in ("noise", "filter_noise"):
        extra = set(getattr(cfg, which)) - {"range"}
        if extra:
            raise InputError(
                "a range sensor's noise has one key, 'range' (m)",
                field=f"{prefix}.{which}.{sorted(extra)[0]}",
            )
    beacons = _beacons(cfg.beacons, f"{prefix}.beacons")
    true = _sigma(
        cfg.noise.get("range", d.sigma["range"][0, 0]), f"{prefix}.noise.range", positive=False
    )
    filt = _sigma(
        cfg.filter_noise.get("range", true), f"{prefix}.filter_noise.range", positive=True
    )
    n = 1 if isinstance(beacons, str) else len(beacons)
    return Resolved(
        STATES,
        tuple(STATE_INDEX[s] for s in STATES),
        nested([np.full((3, 3), true)] * n),
        nested([np.full((3, 3), filt)] * n),
        RangeParams(beacons),
    )


def resolve(inst, city, site=None):
    """Bind ``beacons = "city"`` to the tops of the city's antenna masts."""
    if not isinstance(inst.extra.beacons, str):
        return inst
    field_ = f"sensors.{inst.name}.beacons"
    mask = np.asarray(city.antenna_mask, bool)
    xy = np.asarray(city.antenna_xy, float)[mask]
    top = np.asarray(city.antenna_top_m, float)[mask]
    if xy.shape[0] == 0:
        raise InputError("the city has no antennas to range to", field=field_, value="city")
    beacons = tuple((float(n), float(e), float(u)) for (n, e), u in zip(xy, top, strict=True))
    sig = np.asarray(inst.sigma_table)[0, 0, 0]
    fsig = np.asarray(inst.filter_sigma_table)[0, 0, 0]
    return dataclasses.replace(
        inst,
        sigma_table=nested([np.full((3, 3), sig)] * len(beacons)),
        filter_sigma_table=nested([np.full((3, 3), fsig)] * len(beacons)),
        extra=RangeParams(beacons),
    )


def ranges(x, beacons):
    """``h(x)``: ``(n_b,)`` distances from the position of ``x (12,)`` to ``beacons (n_b, 3)``."""
    p = jnp.stack([x[STATE_INDEX["x_N"]], x[STATE_INDEX["x_E"]], x[STATE_INDEX["h"]]])
    d = p[None, :] - jnp.asarray(beacons, x.dtype)
    return jnp.sqrt(jnp.sum(d * d, axis=1))


def meas_model(inst) -> MeasModel:
    """The nonlinear ``h``: ranges to the instance's beacons (static constants)."""
    if isinstance(inst.extra.beacons, str):
        raise ValueError(f"sensor {inst.name}: beacons = 'city' must be resolved with the city")
    b = np.asarray(inst.extra.beacons, float)
    return MeasModel(h=lambda x, aux=None: ranges(x, b))


class RangeModel(SensorModel):
    """Ranges to fixed beacons (nonlinear ``h``), the beacons optionally the city's masts;
    a constant sigma per beacon by class (the base class's table lookup)."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    needs_city = True
    configure = staticmethod(configure)
    resolve = staticmethod(resolve)
    meas_model = staticmethod(meas_model)


MODEL = RangeModel()
