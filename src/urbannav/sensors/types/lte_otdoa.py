"""LTE positioning: the paper's table (Table 6, default) or OTDOA from the towers in the city.

``noise_model = "table"`` (default, the reproduction): exactly the :mod:`table` model, a
position fix ``(x_N, x_E)`` with sigma by ALT/SL class (Table 6, Eq. 4).

``noise_model = "geometry"`` (issue 13, not in the paper): observed time differences of
arrival, as range differences to a reference tower. Towers ``t_j (nt, 3)`` (``towers``: a
list of ``[x_N, x_E, h]`` in m, or ``"city"``: the top of every antenna mast of the city).
At each acquisition, at the TRUE position ``p``, tower ``j`` is received along the direct
path when it is clear of the buildings, or, with ``nlos = "reflect"``, through a single wall
bounce with excess path ``e_j`` (:mod:`urbannav.gnss.lte_links`). Ranges
``r_j = |t_j - p| + e_j + eps_j``, ``eps_j ~ N(0, sigma_r^2)`` (``noise.range``, default
10 m: the RSTD error of one tower, an interpretation), and the measurement is
``z_j = r_j - r_ref`` for the received towers, ``ref`` the nearest received one (the
transmitters are synchronised and the handset clock cancels in the difference);
``h_j(x) = |t_j - p| - |t_ref - p|``, ``R = sigma^2 (I + 1 1^T)`` on the used rows, whitened
(:func:`urbannav.gnss.coupling.tight_measurement`, the same single differences as tight GNSS).
``m = nt`` rows (unused ones zero); valid with >= 2 received towers and the class table's
availability. The rate and delay are the LTE type's (Table 4: 0.25 Hz, 4 s).

A tower inside a building is refused (exit 2 naming ``sensors.NAME.towers``).
Diagnostics (geometry only): ``towers_received``, ``towers_nlos``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import BeforeValidator, Field

from urbannav.errors import InputError
from urbannav.gnss import coupling as _coupling
from urbannav.gnss.lte_links import tower_links
from urbannav.gnss.visibility import scene_from_city
from urbannav.measurement import MeasModel
from urbannav.sensors.types import Resolved, nested
from urbannav.sensors.types import table as _table
from urbannav.sensors.types.base import SensorModel, class_index, class_table, positive_sigma
from urbannav.sensors.types.gnss import POS, _cast, digest, inside
from urbannav.sensors.types.range import _beacons, _schema_beacons

#: the LTE sensor's own keys (``nlos`` is the gnss model's key, shared)
SCHEMA: dict[str, tuple[Any, Any]] = {
    "noise_model": (
        Literal["table", "geometry"] | None,
        Field(None, description='lte: "table" (Table 6, default) or "geometry" (OTDOA, towers)'),
    ),
    "towers": (
        Annotated[Any, BeforeValidator(_schema_beacons)],
        Field(None, description='lte geometry: tower antennas [[x_N, x_E, h], ...] m or "city"'),
    ),
}
FIELDS: tuple[str, ...] = (*SCHEMA, "nlos")
MAX_REFLECTORS = 8
DEFAULT_RANGE_SIGMA_M = 10.0


@dataclass(frozen=True)
class OtdoaParams:
    """``noise_model``; for geometry: ``towers`` (or ``"city"`` until resolved), ``nlos``, the
    true and filter range sigma, the scene (NumPy, set by :func:`resolve`)."""

    noise_model: str
    towers: Any = None
    nlos: str = "exclude"
    sigma_m: float = DEFAULT_RANGE_SIGMA_M
    filter_sigma_m: float = DEFAULT_RANGE_SIGMA_M
    scene: Any = None  #: a :class:`Held` scene: compared and hashed by its digest


@dataclass(frozen=True)
class Held:
    """Set-up arrays bound to an instance, compared and hashed by their digest ``key`` (so
    that a compiled program closed over them is shared only with the same city's)."""

    scene: Any = dataclasses.field(compare=False, hash=False)
    key: str = ""


def _geometry(cfg) -> bool:
    return (cfg.noise_model or "table") == "geometry"


def _range_sigma(value: Any, field_: str) -> float:
    return positive_sigma(value, field_, "the range sigma", "m")


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Table mode: the table model's resolution; geometry: towers, nlos and the range sigma."""
    if not _geometry(cfg):
        for key in ("towers", "nlos"):
            if getattr(cfg, key) is not None:
                raise InputError('only noise_model = "geometry" takes this setting',
                                 field=f"{prefix}.{key}", value=getattr(cfg, key))  # fmt: skip
        res = _table.configure(cfg, d, rate_hz, prefix)
        return res._replace(extra=OtdoaParams("table"))
    for which in ("noise", "filter_noise"):
        extra = set(getattr(cfg, which)) - {"range"}
        if extra:
            raise InputError(
                "an OTDOA sensor's noise has one key, 'range' (m)",
                field=f"{prefix}.{which}.{sorted(extra)[0]}",
            )
    towers = _beacons(cfg.towers, f"{prefix}.towers")
    if not isinstance(towers, str) and len(towers) < 2:
        raise InputError("OTDOA needs at least 2 towers", field=f"{prefix}.towers", value=towers)
    sig = _range_sigma(cfg.noise.get("range", DEFAULT_RANGE_SIGMA_M), f"{prefix}.noise.range")
    fsig = _range_sigma(cfg.filter_noise.get("range", sig), f"{prefix}.filter_noise.range")
    n = 2 if isinstance(towers, str) else len(towers)
    ones = nested([np.ones((3, 3))] * n)
    p = OtdoaParams("geometry", towers, cfg.nlos or "exclude", sig, fsig)
    return Resolved(("x_N", "x_E", "h"), POS, ones, ones, p)


def resolve(inst, city, site=None):
    """Geometry: bind ``towers = "city"`` to the antenna tops, refuse towers inside buildings,
    keep the obstacle scene."""
    p: OtdoaParams = inst.extra
    if p.noise_model != "geometry":
        return inst
    field_ = f"sensors.{inst.name}.towers"
    towers = p.towers
    if isinstance(towers, str):
        mask = np.asarray(city.antenna_mask, bool)
        xy = np.asarray(city.antenna_xy, float)[mask]
        top = np.asarray(city.antenna_top_m, float)[mask]
        if xy.shape[0] < 2:
            raise InputError("the city has fewer than 2 antennas for OTDOA", field=field_,
                             value="city")  # fmt: skip
        towers = tuple((float(a), float(b), float(c)) for (a, b), c in zip(xy, top, strict=True))
    scene = scene_from_city(city, dtype=None)
    arr = np.asarray(towers, float)
    ins = inside(scene, arr)
    if ins.any():
        j = int(np.argmax(ins))
        raise InputError(f"tower {j} lies inside a building", field=f"{field_}[{j}]",
                         value=list(arr[j]))  # fmt: skip
    n = len(towers)
    ones = nested([np.ones((3, 3))] * n)
    extra = dataclasses.replace(p, towers=towers, scene=Held(scene, digest(scene)))
    return dataclasses.replace(inst, sigma_table=ones, filter_sigma_table=ones, extra=extra)


def meas_model(inst) -> MeasModel:
    """Table: the selection of Eq. 4; geometry: whitened range differences (module doc)."""
    if inst.extra.noise_model != "geometry":
        return _table.meas_model(inst)
    return MeasModel(h=_coupling.tight_h)


def sigma_valid(inst, env, p, dtype):
    """Table: Table 6 by class; geometry: the whitened 1 and the class availability."""
    if inst.extra.noise_model != "geometry":
        return class_table(env, p)
    a, s = class_index(env)
    return jnp.ones((inst.m,), dtype), p.available[a, s]


def _links(inst, x_true, dtype):
    p: OtdoaParams = inst.extra
    if p.scene is None or isinstance(p.towers, str):
        raise ValueError(f"sensor {inst.name}: OTDOA towers not resolved with the city")
    scene = _cast(p.scene.scene, dtype)
    towers = jnp.asarray(np.asarray(p.towers, float), dtype)
    pos = jnp.asarray(x_true, dtype)[jnp.asarray(POS)]
    return towers, tower_links(scene, pos, towers, nlos=p.nlos, max_reflectors=MAX_REFLECTORS)


def _acquire(inst, x_true, env, key, k, dtype, params):
    """Geometry: ``((z, ones, valid, aux), link)`` of the acquisition at step ``k``; valid also
    needs the class availability of ``params`` (the traced ``NoiseParams.available``)."""
    p: OtdoaParams = inst.extra
    towers, link = _links(inst, x_true, dtype)
    eps = jax.random.normal(key, link.range_m.shape, dtype)
    r = link.range_m + link.excess_m + jnp.asarray(p.sigma_m, dtype) * eps
    sig_f = jnp.full(r.shape, p.filter_sigma_m, dtype)
    z, ones, valid, aux = _coupling.tight_measurement(towers, r, sig_f, link.received,
                                                      -link.range_m)  # fmt: skip
    a, s = class_index(env)
    out = (z.astype(dtype), ones.astype(dtype), valid & params.available[a, s], aux)
    return out, link


def measure(inst, x_true, env, key, k, dtype, params, filter_params=None):
    """Geometry: the OTDOA acquisition ``(z, ones, valid, aux)``; table: None (Eq. 4 path)."""
    if inst.extra.noise_model != "geometry":
        return None
    return _acquire(inst, x_true, env, key, k, dtype, params)[0]


def measure_diagnostics(inst, x_true, env, key, k, dtype, params, filter_params=None):
    """Geometry: the acquisition and its diagnostics from one evaluation of the tower links
    (what the engine records: the latest acquisition's towers); table: None."""
    if inst.extra.noise_model != "geometry":
        return None
    out, link = _acquire(inst, x_true, env, key, k, dtype, params)
    return out, _diagnostics_of(link, dtype)


def diagnostic_names(inst) -> tuple[str, ...]:
    """Geometry: received and NLOS towers per step; table: none."""
    return ("towers_received", "towers_nlos") if inst.extra.noise_model == "geometry" else ()


def _diagnostics_of(link, dtype):
    return (jnp.sum(link.received).astype(dtype), jnp.sum(link.nlos).astype(dtype))


def diagnostics(inst, x_true, env, k, dtype, params=None):
    """Values of :func:`diagnostic_names` at the true state."""
    if inst.extra.noise_model != "geometry":
        return ()
    return _diagnostics_of(_links(inst, x_true, dtype)[1], dtype)


class OtdoaModel(SensorModel):
    """LTE: the table model (Table 6) or OTDOA from the towers (own acquisition; module doc)."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    needs_city = True
    configure = staticmethod(configure)
    resolve = staticmethod(resolve)
    meas_model = staticmethod(meas_model)
    sigma_valid = staticmethod(sigma_valid)
    measure = staticmethod(measure)
    measure_diagnostics = staticmethod(measure_diagnostics)
    diagnostic_names = staticmethod(diagnostic_names)
    diagnostics = staticmethod(diagnostics)

    def has_own_acquisition(self, inst) -> bool:
        """Geometry mode only (table mode: Eq. 4, :func:`measure` returns None)."""
        return inst.extra.noise_model == "geometry"


MODEL = OtdoaModel()
