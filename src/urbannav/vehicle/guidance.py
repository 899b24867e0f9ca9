"""Commanded state histories and the LQR control law (Sec. III.C Eq. 3; Sec. IV.A tests 1-6).

Profiles (built at set-up, NumPy):

* ``"centreline"`` (tests 1-4): constant altitude ``alt_m`` along the street centreline
  ``x_E = east_m``, heading ``heading_rad`` (north), at the level trim; constant gain.
* ``"sinusoid"`` (tests 5, 6): ``h(s) = alt_m + sgn A sin(2 pi s / lambda)`` with ``s`` the
  ground distance flown, ``sgn = +1`` for ``start="up"`` and ``-1`` for ``"down"``. With
  airspeed V held, ``ds/dt = V cos(gamma)``, ``tan(gamma) = dh/ds``, and the path turns at
  ``d gamma/dt = V cos(gamma) h''/(1 + h'^2)``. At each phase of the wave the aircraft is
  re-trimmed as a quasi-steady pull-up: ``trim.trim(..., gamma, pitch_rate_rps=q,
  alpha_rate_rps=d alpha/dt, pitch_accel_rps2=dq/dt)`` with ``q = d gamma/dt + d alpha/dt``
  (a fixed point over the trims, 3 passes), which gives consistent commands ``alpha``,
  ``theta = alpha + gamma``, ``q = d theta/dt``, ``V_T`` and feed-forward inputs;
  the LQR gain is re-designed at each trim (gain scheduling on the phase). 64 phases per
  wavelength, periodic cubic splines in between.

The x_N state has no command (zero column of K); ``x_cmd[:, x_N]`` holds the reference
along-track position for information only.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from urbannav.errors import InputError
from urbannav.states import ALPHA, N_INPUTS, N_STATES, PSI, THETA, XE, XN, H
from urbannav.states import Q as QI
from urbannav.vehicle.dynamics import saturate
from urbannav.vehicle.lqr import design, full_gain
from urbannav.vehicle.params import AircraftParams
from urbannav.vehicle.trim import trim

PROFILES: tuple[str, ...] = ("centreline", "sinusoid")
_N_PHASE = 64


class GuidancePlan(NamedTuple):
    """Per-step commands: ``x_cmd`` (n, 12), feed-forward/trim input ``u_ff`` (n, 4) and gain
    ``K`` (n, 4, 12) (STATE order, zero x_N column); NumPy float64."""

    x_cmd: np.ndarray
    u_ff: np.ndarray
    K: np.ndarray


def _check(name: str, val, positive: bool = False, nonneg: bool = False) -> float:
    try:
        v = float(val)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=f"guidance.{name}", value=val) from None
    if not math.isfinite(v):
        raise InputError("must be finite", field=f"guidance.{name}", value=val)
    if positive and v <= 0.0:
        raise InputError("must be positive", field=f"guidance.{name}", value=val)
    if nonneg and v < 0.0:
        raise InputError("must not be negative", field=f"guidance.{name}", value=val)
    return v


def _trim_or_raise(params, V, gamma, alt, heading, q, z0, what, adot=0.0, qdot=0.0):
    try:
        return trim(
            params,
            V,
            gamma,
            alt,
            heading_rad=heading,
            pitch_rate_rps=q,
            alpha_rate_rps=adot,
            pitch_accel_rps2=qdot,
            z0=z0,
        )
    except InputError as err:
        raise InputError(
            f"{what}: {err.message}", field=err.field.replace("trim.", "guidance."), value=err.value
        ) from None


def _z_of(tr) -> np.ndarray:
    x, u = tr.x, tr.u
    return np.array([x[ALPHA], x[5], x[THETA], u[0], u[1], u[2], u[3]])


def plan(
    profile: str,
    *,
    params: AircraftParams,
    n_steps: int,
    dt_s: float,
    alt_m: float,
    airspeed_mps: float = 30.0,
    east_m: float = 0.0,
    heading_rad: float = 0.0,
    x_north0_m: float = 5.0,
    amplitude_m: float = 12.0,
    wavelength_m: float = 340.0,
    start: str = "up",
    rho_bar: float = 10.0,
) -> GuidancePlan:
    """Commanded states, trim inputs and gains for ``n_steps`` steps ``t_k = k dt_s``.

    Raises :class:`InputError` for an unknown profile or start, non-positive ``n_steps``,
    ``dt_s``, ``airspeed_mps``, ``wavelength_m``, ``rho_bar``, a negative amplitude, or a
    sinusoid the aircraft cannot fly (no trim within the input limits at some phase).
    """
    if profile == "centerline":
        profile = "centreline"
    if profile not in PROFILES:
        raise InputError(
            f"unknown guidance profile; known: {', '.join(PROFILES)}",
            field="guidance.profile",
            value=profile,
        )
    if start not in ("up", "down"):
        raise InputError("start must be 'up' or 'down'", field="guidance.start", value=start)
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise InputError("must be a positive integer", field="guidance.n_steps", value=n_steps)
    dt = _check("dt_s", dt_s, positive=True)
    V = _check("airspeed_mps", airspeed_mps, positive=True)
    alt = _check("alt_m", alt_m)
    east = _check("east_m", east_m)
    psi = _check("heading_rad", heading_rad)
    xn0 = _check("x_north0_m", x_north0_m)
    amp = _check("amplitude_m", amplitude_m, nonneg=True)
    lam = _check("wavelength_m", wavelength_m, positive=True)
    rho = _check("rho_bar", rho_bar, positive=True)
    n = int(n_steps)
    t = np.arange(n) * dt

    if profile == "centreline" or amp == 0.0:
        tr = _trim_or_raise(params, V, 0.0, alt, psi, 0.0, None, "level trim")
        K11, _, _ = design(params, tr.x, tr.u, rho)
        x_cmd = np.tile(tr.x, (n, 1))
        s = V * t
        x_cmd[:, XN] = xn0 + s * math.cos(psi)
        x_cmd[:, XE] = east + s * math.sin(psi)
        u_ff = np.tile(tr.u, (n, 1))
        K = np.broadcast_to(full_gain(K11), (n, N_INPUTS, N_STATES)).copy()
        return GuidancePlan(x_cmd=x_cmd, u_ff=u_ff, K=K)

    sgn = 1.0 if start == "up" else -1.0
    k = 2.0 * math.pi / lam

    def slope(s):
        return sgn * amp * k * np.cos(k * s)

    # ground distance flown: ds/dt = V cos(gamma) = V / sqrt(1 + h'^2)
    sol = solve_ivp(
        lambda _t, s: V / np.sqrt(1.0 + slope(s) ** 2),
        (0.0, max(t[-1], dt)),
        [0.0],
        t_eval=t,
        rtol=1e-11,
        atol=1e-9,
    )
    s = sol.y[0]

    # quasi-steady pull-up trims over one wavelength (phase grid), gains at each
    ph = np.linspace(0.0, 2.0 * math.pi, _N_PHASE, endpoint=False)
    hp = sgn * amp * k * np.cos(ph)
    hpp = -sgn * amp * k * k * np.sin(ph)
    gam = np.arctan(hp)
    gdot = V * np.cos(gam) * hpp / (1.0 + hp * hp)
    what = (
        f"sinusoid (amplitude {amp:g} m, wavelength {lam:g} m, max climb "
        f"{math.degrees(np.max(np.abs(gam))):.1f} deg) cannot be flown"
    )
    grid = np.append(ph, 2.0 * math.pi)

    def periodic(values):
        vals = np.concatenate([values, values[:1]], axis=0)
        return CubicSpline(grid, vals, axis=0, bc_type="periodic")

    # d/dt along the path = k V cos(gamma) d/dphase
    ddt = k * V * np.cos(gam)
    adot = np.zeros(_N_PHASE)
    qdot = np.zeros(_N_PHASE)
    qs = gdot.copy()
    zs = np.zeros((_N_PHASE, 7))
    n_pass = 3  # fixed point: q = gamma_dot + alpha_dot, alpha from the previous pass's trims
    for i_pass in range(n_pass):
        z0 = None if i_pass == 0 else zs[0]
        for j in range(_N_PHASE):
            tr = _trim_or_raise(
                params,
                V,
                float(gam[j]),
                alt,
                psi,
                float(qs[j]),
                z0,
                what,
                adot=float(adot[j]),
                qdot=float(qdot[j]),
            )
            z0 = _z_of(tr)
            zs[j] = z0
        if i_pass < n_pass - 1:
            adot = periodic(zs[:, 0])(ph, 1) * ddt
            qs = gdot + adot
            qdot = periodic(qs)(ph, 1) * ddt
    Ks = np.zeros((_N_PHASE, N_INPUTS, N_STATES))
    for j in range(_N_PHASE):
        x_j = np.zeros(N_STATES)
        x_j[[H, 3, ALPHA, 5, THETA, PSI, QI]] = [alt, V, zs[j, 0], zs[j, 1], zs[j, 2], psi, qs[j]]
        K11, _, _ = design(params, x_j, zs[j, 3:7], rho)
        Ks[j] = full_gain(K11)

    phase = np.mod(k * s, 2.0 * math.pi)
    z_t = periodic(zs)(phase)
    K_t = periodic(Ks)(phase)
    q_t = periodic(qs)(phase)

    x_cmd = np.zeros((n, N_STATES))
    x_cmd[:, XN] = xn0 + s * math.cos(psi)
    x_cmd[:, XE] = east + s * math.sin(psi)
    x_cmd[:, H] = alt + sgn * amp * np.sin(k * s)
    x_cmd[:, 3] = V
    x_cmd[:, ALPHA] = z_t[:, 0]
    x_cmd[:, 5] = z_t[:, 1]
    x_cmd[:, THETA] = z_t[:, 2]
    x_cmd[:, PSI] = psi
    x_cmd[:, QI] = q_t
    u_ff = z_t[:, 3:7]
    K_t[:, :, XN] = 0.0
    return GuidancePlan(x_cmd=x_cmd, u_ff=u_ff, K=K_t)


def _wrap_pi(a):
    """Wrap to (-pi, pi]: ``pi - mod(pi - a, 2 pi)``."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)


def control(x_cmd_k, u_ff_k, K_k, x_hat, params: AircraftParams):
    """Eq. 3: ``u = sat(K (x_cmd - x_hat) + u_trim)`` with the psi difference wrapped to
    (-pi, pi]. ``x_cmd_k`` (12,), ``u_ff_k`` (4,), ``K_k`` (4, 12), ``x_hat`` (12,) -> (4,).
    Pure JAX (jit/vmap-safe); dtype follows ``x_hat``."""
    x_hat = jnp.asarray(x_hat)
    dt = x_hat.dtype
    e = jnp.asarray(x_cmd_k, dt) - x_hat
    e = e.at[PSI].set(_wrap_pi(e[PSI]))
    u = jnp.asarray(K_k, dt) @ e + jnp.asarray(u_ff_k, dt)
    return saturate(u, params)
