"""Trim (steady flight) of the nonlinear model by least squares on f(x, u) = 0.

Given airspeed V, flight-path angle gamma, altitude h and heading psi, with wings level
(phi = 0) and p = r = 0, solve for ``z = [alpha, beta, theta, delta_a, delta_e, delta_r, F_T]``
such that ``dV = dalpha = dbeta = dp = dq = dr = 0`` and ``dh = V sin(gamma)`` (7 equations,
7 unknowns; ``scipy.optimize.least_squares`` with the exact Jacobian from ``jax.jacfwd``, in
float64). Level flight: theta = alpha (Table 8). ``pitch_rate_rps`` (q), ``alpha_rate_rps``
and ``pitch_accel_rps2`` give the quasi-steady pull-up used by the guidance on curved paths
(``theta_dot = q``, ``dalpha = alpha_rate``, ``dq = pitch_accel``; then ``d gamma/dt = q -
alpha_rate``).

Set-up code: NumPy in and out, float64 regardless of the global JAX precision.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from urbannav.errors import InputError
from urbannav.states import INPUT_NAMES, N_STATES
from urbannav.vehicle.dynamics import derivatives, input_limits, lift_coefficient
from urbannav.vehicle.params import AircraftParams

#: Largest |f| (of the steady components) accepted as a trim.
TRIM_TOL = 1e-8


class Trim(NamedTuple):
    """A trim point: state ``x`` (12,) and input ``u`` (4,), float64 NumPy arrays."""

    x: np.ndarray
    u: np.ndarray


def _assemble(z, V, gamma, h, psi, q):
    """State (12,) and input (4,) from the unknowns ``z`` (7,) and the fixed values."""
    zero = jnp.zeros((), z.dtype)
    x = jnp.stack(
        [zero, zero, zero + h, zero + V, z[0], z[1], zero, z[2], zero + psi, zero, zero + q, zero]
    )
    u = jnp.stack([z[3], z[4], z[5], z[6]])
    return x, u


def trim_residual(
    params: AircraftParams,
    x,
    u,
    gamma_rad=0.0,
    pitch_rate_rps=0.0,
    alpha_rate_rps=0.0,
    pitch_accel_rps2=0.0,
):
    """Steady-flight residual (10,): ``[dh - V sin(gamma), dV, dalpha - alpha_rate, dbeta,
    dphi, dtheta - q_cmd, dpsi, dp, dq - pitch_accel, dr]`` of ``f(x, u)``; zero at a trim."""
    f = derivatives(x, u, params)
    x = jnp.asarray(x)
    return jnp.stack(
        [
            f[2] - x[3] * jnp.sin(gamma_rad),
            f[3],
            f[4] - alpha_rate_rps,
            f[5],
            f[6],
            f[7] - pitch_rate_rps,
            f[8],
            f[9],
            f[10] - pitch_accel_rps2,
            f[11],
        ]
    )


@jax.jit
def _res(z, params, V, gamma, h, psi, q, adot, qdot):
    x, u = _assemble(z, V, gamma, h, psi, q)
    f = derivatives(x, u, params)
    return jnp.stack(
        [f[3], f[4] - adot, f[5], f[9], f[10] - qdot, f[11], f[2] - V * jnp.sin(gamma)]
    )


_jac = jax.jit(jax.jacfwd(_res))


#: the residual of a found trim, compiled once (eager evaluation of the model op by op cost
#: ~25 ms per trim: most of a sinusoid plan's 192 trims)
_residual = jax.jit(trim_residual)


@jax.jit
def _lift_curve_max(params: AircraftParams):
    """``(alpha at CL_max, CL_max)`` of the blended static lift curve on 20001 points of
    ``0 <= alpha <= pi/2`` (compiled once per dtype)."""
    a = jnp.linspace(0.0, math.pi / 2, 20001)
    cl = lift_coefficient(a, params)
    i = jnp.argmax(cl)
    return a[i], cl[i]


def _lift_max(params: AircraftParams) -> tuple[float, float]:
    with jax.enable_x64(True):
        a, cl = _lift_curve_max(jax.tree.map(float, params))
    return float(a), float(cl)


def stall_speed_mps(params: AircraftParams, gamma_rad: float = 0.0) -> float:
    """Estimated 1-g stall speed ``sqrt(2 m g cos(gamma) / (rho S CL_max))`` (m/s), with
    CL_max the maximum of the blended static lift curve over 0 < alpha < pi/2."""
    cl_max = _lift_max(params)[1]
    return math.sqrt(
        2.0
        * params.mass_kg
        * params.g_mps2
        * math.cos(gamma_rad)
        / (params.rho_kgm3 * params.S_m2 * cl_max)
    )


def _alpha_stall(params: AircraftParams) -> float:
    return _lift_max(params)[0]


def trim(
    params: AircraftParams,
    airspeed_mps: float,
    gamma_rad: float = 0.0,
    alt_m: float = 0.0,
    *,
    heading_rad: float = 0.0,
    pitch_rate_rps: float = 0.0,
    alpha_rate_rps: float = 0.0,
    pitch_accel_rps2: float = 0.0,
    z0: np.ndarray | None = None,
) -> Trim:
    """Trim state and input for steady wings-level flight at ``airspeed_mps`` and ``gamma_rad``.

    Returns :class:`Trim` with ``x`` (12,) (x_N = x_E = 0, h = ``alt_m``, psi = ``heading_rad``)
    and ``u`` (4,). ``z0`` (7,) is an optional initial guess ``[alpha, beta, theta, da, de, dr,
    F_T]`` (warm start). Raises :class:`InputError` when the inputs are not finite, the speed is
    not positive, or no trim exists: the solver does not converge to ``|f| < 1e-8``, the
    solution is past the stall angle (below stall speed), or an input is outside its limits
    (e.g. beyond the thrust limit for a steep climb, or a negative thrust for a steep descent).
    """
    for name, val in (
        ("airspeed_mps", airspeed_mps),
        ("gamma_rad", gamma_rad),
        ("alt_m", alt_m),
        ("heading_rad", heading_rad),
        ("pitch_rate_rps", pitch_rate_rps),
        ("alpha_rate_rps", alpha_rate_rps),
        ("pitch_accel_rps2", pitch_accel_rps2),
    ):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
            raise InputError("must be a finite number", field=f"trim.{name}", value=val)
    V = float(airspeed_mps)
    gamma = float(gamma_rad)
    if V <= 0.0:
        raise InputError("airspeed must be positive", field="trim.airspeed_mps", value=V)
    if abs(gamma) >= math.radians(60.0):
        raise InputError(
            "flight-path angle must be within +/- 60 deg", field="trim.gamma_rad", value=gamma
        )
    args = (
        float(V),
        gamma,
        float(alt_m),
        float(heading_rad),
        float(pitch_rate_rps),
        float(alpha_rate_rps),
        float(pitch_accel_rps2),
    )
    with jax.enable_x64(True):
        p64 = jax.tree.map(float, params)
        if z0 is None:
            qbar_s = 0.5 * params.rho_kgm3 * V * V * params.S_m2
            w = params.mass_kg * params.g_mps2
            a_guess = min(
                max((w * math.cos(gamma) / qbar_s - params.CL0) / params.CL_alpha, -0.2), 0.3
            )
            f_guess = qbar_s * params.CD0 + w * math.sin(gamma)
            z0 = np.array([a_guess, 0.0, a_guess + gamma, 0.0, 0.0, 0.0, f_guess])
        z0 = np.asarray(z0, dtype=np.float64)

        def fun(z):
            return np.asarray(_res(jnp.asarray(z), p64, *args))

        def jac(z):
            return np.asarray(_jac(jnp.asarray(z), p64, *args))

        sol = least_squares(
            fun, z0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400
        )
        z = sol.x
        x, u = _assemble(jnp.asarray(z), *args[:5])
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        resid = float(np.max(np.abs(np.asarray(_residual(p64, x, u, gamma, *args[4:])))))

    where = f"V = {V:g} m/s, gamma = {math.degrees(gamma):g} deg"
    if not np.all(np.isfinite(z)) or resid > TRIM_TOL:
        v_stall = stall_speed_mps(params, gamma)
        if V < 1.05 * v_stall:
            raise InputError(
                f"no trim at {where}: below the stall speed (about {v_stall:.1f} m/s)",
                field="trim.airspeed_mps",
                value=V,
            )
        raise InputError(
            f"no trim at {where}: the solver did not converge (residual {resid:.2e})",
            field="trim.airspeed_mps",
            value=V,
        )
    if z[0] >= _alpha_stall(params) or z[0] <= -_alpha_stall(params):
        raise InputError(
            f"no trim at {where}: alpha = {z[0]:.3f} rad is past stall; below the stall "
            f"speed (about {stall_speed_mps(params, gamma):.1f} m/s)",
            field="trim.airspeed_mps",
            value=V,
        )
    lo, hi = input_limits(params)
    for i, name in enumerate(INPUT_NAMES):
        if u[i] < lo[i] - 1e-12 or u[i] > hi[i] + 1e-12:
            unit = "N" if name == "F_T" else "rad"
            raise InputError(
                f"no trim at {where}: needs {name} = {u[i]:.4g} {unit}, outside its limits "
                f"[{lo[i]:.4g}, {hi[i]:.4g}]",
                field="trim.gamma_rad" if name == "F_T" else "trim.airspeed_mps",
                value=float(u[i]),
            )
    assert x.shape == (N_STATES,)
    return Trim(x=x, u=u)
