"""GNSS velocity from Doppler: the receiver's range-rate measurements of the satellites it
receives in the city, solved for the aircraft's NED ground velocity (issue 32 item 2; not in
the paper). The satellites, the health, the elevation mask, the line of sight and the NLOS
reflections are those of the ``gnss`` type (:mod:`urbannav.sensors.types.gnss`: the same
:class:`~urbannav.sensors.types.gnss.Bound` from its ``resolve``, the same
:func:`urbannav.gnss.visibility.receiver_visibility` at the TRUE position).

At acquisition step ``k`` (``t = k dt`` after the epoch), for each used channel ``i`` (the
``max_sats`` highest received satellites) with unit line of sight ``u_i = (s_i - p)/|s_i - p|``
in the local ``(x_N, x_E, h)`` frame:

1. satellite velocity ``v_sat,i = d s_i / dt``: the orbit propagation differentiated in time
   (``jax.jvp`` of :func:`urbannav.gnss.orbits.sat_local`); the receiver knows it (from the
   almanac/ephemeris) and uses the same values, so it cancels exactly: only the aircraft's
   velocity, the clock drift, the noise and the NLOS errors reach the solution;
2. range rate (m/s; the Doppler shift is ``f_D = -rr / lambda``)
   ``rr_i = u_i . (v_sat,i - v_p) + d + e_dot_i + eps_i``, ``v_p = [v_N, v_E, -v_D]`` the
   aircraft's ground velocity (air velocity plus the wind in wind), ``d ~ N(0,
   CLOCK_DRIFT_SIGMA_MPS^2)`` the receiver clock drift drawn per acquisition (estimated, so it
   cancels), ``eps_i ~ N(0, sigma^2)`` with the constant ``sigma = doppler_sigma_mps``;
3. NLOS (``nlos = "reflect"``): a blocked satellite received by a single wall bounce carries
   its excess path ``e_i`` (:mod:`urbannav.gnss.visibility`), and its range rate the time
   derivative ``e_dot_i = d e_i / dt`` along the true motion of receiver and satellite
   (``jax.jvp`` of the visibility in ``(p, s)`` with tangents ``(v_p, v_sat)``; for the
   far-field specular path ``e = 2 d_p (u . n)``: ``e_dot ~= 2 (v_p . n)(u . n)``, the image
   receiver's Doppler). A deterministic error: a receiver flying along a wall sees almost
   none, one crossing the street up to ``2 |v_p . n|``. Diffuse multipath is not modelled;
4. the receiver's weighted least squares, unknowns ``[v_N, v_E, v_D, d]``, rows
   ``g_i = [-u_N, -u_E, +u_U, 1]`` of ``y_i = rr_i - u_i . v_sat,i``, weights ``w_i =
   1 / sigma_f^2`` on used rows: ``[v, d] = (G^T W G)^-1 G^T W y`` (linear: exact in one
   step), covariance ``P = (G^T W G)^-1`` (Kaplan & Hegarty 2017, Sec. 11.2.2); valid with
   >= 4 satellites (no satellite: invalid);
5. into the filter as the loose fix is (:mod:`urbannav.gnss.coupling`): ``R = P[:3, :3] =
   L L^T`` whitened, ``z = L^-1 v_hat``, ``h(x) = L^-1 v_g(x)``, sigma ones, ``aux`` the
   ``L^-1`` of the acquisition; every estimator fuses it unchanged.

``h``: ``v_g(x) = C_nb(phi, theta, psi) V_T [ca cb, sb, sa cb] (+ [w_N, w_E(, w_D)] =
x[12:])`` (:func:`urbannav.vehicle.specific_force.ground_velocity_ned`; in still air the air
velocity). The components are ground-relative (:meth:`ground_relative`): in wind the engine
gives the acquisition the whole true ``[x, wind]``, so the truth measures ``v_air + wind``;
a filter that estimates the wind (14 states) predicts ``v_air + w``, one that does not,
``v_air``.

The line of sight is taken at the true position (a receiver uses its own fix: a position
error of 10 m turns ``u_i`` by 5e-7 rad, a range-rate error below 2 mm/s).

Keys (``[sensors.NAME]``, ``type = "gnss_velocity"``): ``constellations``, ``almanac``,
``mask_deg``, ``nlos``, ``max_sats`` as for ``gnss`` (the same defaults); its own
``doppler_sigma_mps`` (the range-rate 1-sigma, default the catalogue's ``noise.range_rate``,
0.05 m/s; ``filter_noise.range_rate`` the filter's). Diagnostics: ``sats_used`` (satellites
in the solution), ``sats_nlos`` (of those, received by reflection only).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import Field

from urbannav.errors import InputError
from urbannav.gnss.orbits import sat_local
from urbannav.gnss.visibility import receiver_visibility
from urbannav.measurement import MeasModel
from urbannav.sensors.types import Resolved, nested
from urbannav.sensors.types import gnss as _gnss
from urbannav.sensors.types.base import SensorModel, class_index, positive_sigma
from urbannav.states import STATE_INDEX
from urbannav.vehicle.specific_force import ground_velocity_ned

SCHEMA: dict[str, tuple[Any, Any]] = {
    "doppler_sigma_mps": (
        float | None,
        Field(
            None,
            gt=0.0,
            le=100.0,
            allow_inf_nan=False,
            description="gnss_velocity: range-rate (Doppler) 1-sigma per satellite (m/s), 0.05",
        ),
    ),
}
#: the gnss keys this model takes too (declared by the gnss model)
SHARED = ("constellations", "almanac", "mask_deg", "nlos", "max_sats")
FIELDS: tuple[str, ...] = tuple(SCHEMA) + SHARED
#: the states the ground velocity depends on (plus the wind states, when estimated)
STATES = ("V_T", "alpha", "beta", "phi", "theta", "psi")
IDX = tuple(STATE_INDEX[s] for s in STATES)
POS = _gnss.POS
M = 3
NOISE_KEYS = ("range_rate",)
DIAGNOSTICS = ("sats_used", "sats_nlos")
#: receiver clock drift 1-sigma (m/s), drawn per acquisition and estimated (interpretation: a
#: TCXO's frequency offset of ~3e-8 times c; it cancels in the solution)
CLOCK_DRIFT_SIGMA_MPS = 10.0
MIN_SATS = 4


@dataclass(frozen=True)
class VelocityParams:
    """Settings (module doc); ``bound``: the gnss type's :class:`~.gnss.Bound` (its
    ``resolve``)."""

    constellations: tuple[str, ...]
    almanac: str | None
    mask_deg: float
    nlos: str
    max_sats: int
    sigma_mps: float
    filter_sigma_mps: float
    bound: Any = None


class VelocityAux(NamedTuple):
    """One acquisition's whitening ``L^-1 (3, 3)`` of ``P[:3, :3] = L L^T``."""

    L_inv: jnp.ndarray


def _positive(value: Any, field_: str) -> float:
    return positive_sigma(value, field_, "a range-rate sigma", "m/s")


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Settings; ``m = 3`` (v_N, v_E, v_D), unit sigma tables (whitened)."""
    for which in ("noise", "filter_noise"):
        extra = set(getattr(cfg, which)) - set(NOISE_KEYS)
        if extra:
            raise InputError("a gnss_velocity sensor's noise key is range_rate (m/s)",
                             field=f"{prefix}.{which}.{sorted(extra)[0]}")  # fmt: skip
    if cfg.doppler_sigma_mps is not None and "range_rate" in cfg.noise:
        raise InputError(
            "give doppler_sigma_mps or noise.range_rate, not both",
            field=f"{prefix}.doppler_sigma_mps",
            value=cfg.doppler_sigma_mps,
        )
    if cfg.doppler_sigma_mps is not None:
        s = _positive(cfg.doppler_sigma_mps, f"{prefix}.doppler_sigma_mps")
    else:
        s = _positive(cfg.noise.get("range_rate", float(d.sigma["range_rate"][0, 0])),
                      f"{prefix}.noise.range_rate")  # fmt: skip
    fs = _positive(cfg.filter_noise.get("range_rate", s), f"{prefix}.filter_noise.range_rate")
    cons = tuple(cfg.constellations or ("gps",))
    if len(set(cons)) != len(cons):
        raise InputError("constellations repeat", field=f"{prefix}.constellations", value=cons)
    if cfg.mask_deg is not None and not (math.isfinite(cfg.mask_deg) and 0 <= cfg.mask_deg < 90):
        raise InputError("elevation mask must be in [0, 90) deg", field=f"{prefix}.mask_deg",
                         value=cfg.mask_deg)  # fmt: skip
    p = VelocityParams(
        constellations=cons,
        almanac=cfg.almanac,
        mask_deg=10.0 if cfg.mask_deg is None else float(cfg.mask_deg),
        nlos=cfg.nlos or "exclude",
        max_sats=12 if cfg.max_sats is None else int(cfg.max_sats),
        sigma_mps=s,
        filter_sigma_mps=fs,
    )
    ones = nested([np.ones((3, 3))] * M)
    return Resolved(STATES, IDX, ones, ones, p)


def resolve(inst, city, site=None):
    """The gnss type's binding (satellites at the site's epoch, obstacles, clock step:
    :func:`urbannav.sensors.types.gnss.resolve`), with this model's three unit rows."""
    out = _gnss.resolve(inst, city, site)
    ones = nested([np.ones((3, 3))] * M)
    return dataclasses.replace(out, sigma_table=ones, filter_sigma_table=ones)


def ground_velocity(x):
    """``v_g (3,)`` NED: :func:`~urbannav.vehicle.specific_force.ground_velocity_ned` of
    ``x[:12]`` plus the wind carried after the 12 states (``x[12:14]``, ``x[14]``), if any."""
    n = x.shape[0]
    if n > 12:  # static: the truth in wind (15) or a filter estimating it (14)
        w_d = x[14] if n > 14 else jnp.zeros((), x.dtype)
        return ground_velocity_ned(x[:12], jnp.stack([x[12], x[13], w_d]))
    return ground_velocity_ned(x)


def velocity_h(x, aux: VelocityAux):
    """Whitened ground velocity ``L^-1 v_g(x)`` (3,) of one state ``x (nx,)``."""
    return aux.L_inv @ ground_velocity(x)


def meas_model(inst) -> MeasModel:
    return MeasModel(h=velocity_h)


def sigma_valid(inst, env, p, dtype):
    """The class table's availability (the receiver adds its own); sigma: the whitened 1."""
    a, s = class_index(env)
    return jnp.ones((inst.m,), dtype), p.available[a, s]


def sky(inst, x_true, k, dtype, rates: bool = True):
    """What the receiver at the true position receives at step ``k`` (module doc), per channel
    ``(ms,)``: ``(u (ms, 3) unit lines of sight, v_sat (ms, 3), used, nlos, e_dot (ms,))``;
    ``v_p``: the true ground velocity in ``(x_N, x_E, h)``. ``rates``: also differentiate
    the excess paths (NLOS) in time (else zeros)."""
    p: VelocityParams = inst.extra
    b = p.bound
    if b is None:
        raise ValueError(f"sensor {inst.name}: gnss_velocity sensor not resolved with the city")
    x = jnp.asarray(x_true, dtype)
    orb = _gnss._cast(b.orbits, dtype)
    scene = _gnss._cast(b.scene, dtype)
    t = jnp.asarray(k, dtype) * jnp.asarray(b.dt_s, dtype)
    sat, vsat = jax.jvp(lambda tt: sat_local(orb, tt, b.origin).astype(dtype), (t,),
                        (jnp.ones((), dtype),))  # fmt: skip
    pos = x[jnp.asarray(POS)]
    v = ground_velocity(x)
    v_p = jnp.stack([v[0], v[1], -v[2]])

    def vis_of(pp, ss):
        vis, sel = receiver_visibility(scene, pp, ss, orb.healthy, mask_deg=p.mask_deg,
                                       nlos=p.nlos, max_sats=p.max_sats)  # fmt: skip
        return vis.excess_m, (vis, sel)

    if rates and p.nlos == "reflect":  # static
        _, e_dot, (vis, sel) = jax.jvp(vis_of, (pos, sat), (v_p, vsat), has_aux=True)
    else:
        _, (vis, sel) = vis_of(pos, sat)
        e_dot = jnp.zeros(sat.shape[0], dtype)
    d = sat[sel] - pos[None, :]
    u = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    return u, vsat[sel], v_p, vis.received[sel], vis.nlos[sel], e_dot[sel]


def geometry(u):
    """Rows ``[-u_N, -u_E, +u_U, 1] (ms, 4)`` of ``y = rr - u . v_sat`` in ``[v_N, v_E, v_D,
    d]`` (module doc)."""
    return jnp.concatenate([-u[:, :2], u[:, 2:3], jnp.ones_like(u[:, :1])], axis=-1)


def wls_velocity(u, y, sigma_mps, used):
    """``(v (3,) NED, drift (), P (4, 4), n_used (), valid ())``: the weighted least squares
    of ``y (ms,)`` (module doc); the normal matrix regularised by ``I`` below 4 satellites
    (the result then meaningless and not valid)."""
    G = geometry(u)
    w = jnp.where(used, 1.0 / jnp.asarray(sigma_mps, y.dtype) ** 2, 0.0)
    n = jnp.sum(used)
    valid = n >= MIN_SATS
    Mn = G.T @ (w[:, None] * G) + jnp.where(valid, 0.0, 1.0) * jnp.eye(4, dtype=y.dtype)
    P = jnp.linalg.inv(Mn)
    sol = P @ (G.T @ (w * jnp.where(used, y, 0.0)))
    return sol[:3], sol[3], P, n, valid


def _counts(used, nlos, dtype):
    return (jnp.sum(used).astype(dtype), jnp.sum(used & nlos).astype(dtype))


def _acquire(inst, x_true, env, key, k, dtype, params, filter_params):
    """``((z (3,), ones (3,), valid (), VelocityAux), (sats_used, sats_nlos))``; nothing
    computed (placeholders, NaN diagnostics) with the availability false in every class."""
    p: VelocityParams = inst.extra

    def real():
        u, vsat, v_p, used, nlos, e_dot = sky(inst, x_true, k, dtype)
        k_drift, k_eps = jax.random.split(key)
        drift = CLOCK_DRIFT_SIGMA_MPS * jax.random.normal(k_drift, (), dtype)
        eps = jax.random.normal(k_eps, (u.shape[0],), dtype)
        rr = jnp.sum(u * (vsat - v_p[None, :]), -1) + drift + e_dot + p.sigma_mps * eps
        y = rr - jnp.sum(u * vsat, -1)  # the receiver removes the satellites' motion
        v, _, P, _, valid = wls_velocity(u, y, p.filter_sigma_mps, used)
        a, s = class_index(env)
        R = jnp.where(valid, P[:3, :3], jnp.eye(3, dtype=dtype))
        L_inv = jnp.linalg.inv(jnp.linalg.cholesky(R)).astype(dtype)
        out = ((L_inv @ v).astype(dtype), jnp.ones(M, dtype), valid & params.available[a, s],
               VelocityAux(L_inv))  # fmt: skip
        return out, _counts(used, nlos, dtype)

    def off():
        nan = jnp.asarray(jnp.nan, dtype)
        out = (jnp.zeros(M, dtype), jnp.ones(M, dtype), jnp.asarray(False),
               VelocityAux(jnp.eye(M, dtype=dtype)))  # fmt: skip
        return out, (nan, nan)

    return jax.lax.cond(_gnss._on(params), real, off)


def measure(inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
    return _acquire(inst, x_true, env, key, k, dtype, params, filter_params)[0]


def measure_diagnostics(inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
    return _acquire(inst, x_true, env, key, k, dtype, params, filter_params)


def diagnostic_names(inst) -> tuple[str, ...]:
    return DIAGNOSTICS


def diagnostics(inst, x_true, env, k, dtype, params) -> tuple:
    """``DIAGNOSTICS`` at the true state at step ``k`` (NaN with the availability off)."""

    def real():
        _, _, _, used, nlos, _ = sky(inst, x_true, k, dtype, rates=False)
        return _counts(used, nlos, dtype)

    nan = jnp.asarray(jnp.nan, dtype)
    return jax.lax.cond(_gnss._on(params), real, lambda: (nan, nan))


class GnssVelocityModel(SensorModel):
    """Doppler velocity of a receiver that sees the city (module doc)."""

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
        return True

    def ground_relative(self, inst) -> tuple[bool, ...]:
        """Every component: the velocity over the ground (in wind ``v_air + wind``)."""
        return (True,) * M


MODEL = GnssVelocityModel()
