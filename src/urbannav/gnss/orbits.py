"""Satellite positions from an almanac: the IS-GPS-200 user algorithm (Table 20-IV, almanac
form: no harmonic corrections, no inclination rate) in JAX.

With ``A = sqrtA^2``, ``n0 = sqrt(mu / A^3)``, ``t_k = t - toa`` (seconds, across weeks):
``M_k = M0 + n0 t_k``; Kepler ``M_k = E_k - e sin E_k`` (Newton, fixed iterations);
``nu_k = atan2(sqrt(1 - e^2) sin E_k, cos E_k - e)``; ``Phi_k = nu_k + omega``;
``r_k = A (1 - e cos E_k)``; ``x' = r_k cos Phi_k``, ``y' = r_k sin Phi_k``;
``Omega_k = Omega0 + (Omegadot - omega_E) t_k - omega_E toa`` (Earth rotation);
``X = x' cos Omega_k - y' cos i sin Omega_k``, ``Y = x' sin Omega_k + y' cos i cos Omega_k``,
``Z = y' sin i`` (ECEF at the time t, WGS-84).

The phase terms are large (``n0 t_k`` grows by 12 rad a day), so :func:`orbit_set` adds them
up at a scenario epoch in float64 NumPy; the jitted :func:`sat_ecef` then only adds
``n0 t`` and ``(Omegadot - omega_E) t`` for ``t`` seconds after the epoch, which float32 handles
(for t of an hour, 1e-7 relative: metres at 26,000 km; use float64 for longer spans).

Positions are at the receive time t; the light time (~0.07 s) and the Earth's rotation during
it (Sagnac, up to ~30 m in range) are left out on both sides of the simulation (the simulated
pseudoranges and the receiver's solution use the same positions), so they cancel.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from urbannav.gnss.almanac import Almanac, check_epoch
from urbannav.gnss.frames import OMEGA_E_RADPS, SECONDS_PER_WEEK, ecef_to_local


class OrbitSet(NamedTuple):
    """Per-satellite orbit terms at a reference epoch (arrays ``(ns,)``; a pytree for jit).

    ``m_ref_rad``: mean anomaly at the epoch; ``node_ref_rad``: Earth-fixed longitude of the
    node at the epoch (IS-GPS-200 ``Omega_k`` at ``t_k = epoch - toa``); ``node_rate_radps`` =
    ``Omegadot - omega_E``; ``healthy``: bool.
    """

    a_m: jnp.ndarray
    e: jnp.ndarray
    i_rad: jnp.ndarray
    argp_rad: jnp.ndarray
    n_radps: jnp.ndarray
    m_ref_rad: jnp.ndarray
    node_ref_rad: jnp.ndarray
    node_rate_radps: jnp.ndarray
    healthy: jnp.ndarray


def _wrap(x):
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def orbit_set(alm: Almanac, epoch_gps_s: float, *, dtype=jnp.float64, file: str = "",
              check: bool = True) -> OrbitSet:  # fmt: skip
    """Orbit terms of ``alm`` at ``epoch_gps_s`` (GPS seconds; set-up, float64 sums)."""
    if check:
        check_epoch(alm, epoch_gps_s, file=file)
    a = alm.sqrt_a_sqrtm.astype(float) ** 2
    n = np.sqrt(alm.mu_m3ps2 / a**3)
    tk = epoch_gps_s - (alm.week * SECONDS_PER_WEEK + alm.toa_s)
    m = _wrap(alm.m0_rad + n * tk)
    node = _wrap(alm.omega0_rad + (alm.omegadot_radps - OMEGA_E_RADPS) * tk
                 - OMEGA_E_RADPS * alm.toa_s)  # fmt: skip
    # dtype None: NumPy float64 (set-up tables that the engine casts to its own dtype)
    f = (lambda x: np.asarray(x, float)) if dtype is None else (lambda x: jnp.asarray(x, dtype))
    return OrbitSet(
        a_m=f(a), e=f(alm.e), i_rad=f(alm.i0_rad), argp_rad=f(alm.argp_rad), n_radps=f(n),
        m_ref_rad=f(m), node_ref_rad=f(node),
        node_rate_radps=f(alm.omegadot_radps - OMEGA_E_RADPS),
        healthy=np.asarray(alm.health == 0) if dtype is None else jnp.asarray(alm.health == 0),
    )  # fmt: skip


def kepler_E(M, e, n_iter: int = 8):
    """Eccentric anomaly from ``M = E - e sin E`` by ``n_iter`` Newton steps from ``E = M``
    (quadratic convergence; e < 0.1 reaches float64 precision in 5)."""
    E = M
    for _ in range(n_iter):
        E = E - (E - e * jnp.sin(E) - M) / (1.0 - e * jnp.cos(E))
    return E


def sat_ecef(orb: OrbitSet, t_s):
    """ECEF positions (..., ns, 3) m at ``t_s`` (...) seconds after the epoch of ``orb``."""
    t = jnp.asarray(t_s, orb.a_m.dtype)[..., None]
    M = orb.m_ref_rad + orb.n_radps * t
    E = kepler_E(M, orb.e)
    nu = jnp.arctan2(jnp.sqrt(1.0 - orb.e**2) * jnp.sin(E), jnp.cos(E) - orb.e)
    phi = nu + orb.argp_rad
    r = orb.a_m * (1.0 - orb.e * jnp.cos(E))
    xp, yp = r * jnp.cos(phi), r * jnp.sin(phi)
    node = orb.node_ref_rad + orb.node_rate_radps * t
    ci, si = jnp.cos(orb.i_rad), jnp.sin(orb.i_rad)
    cn, sn = jnp.cos(node), jnp.sin(node)
    return jnp.stack([xp * cn - yp * ci * sn, xp * sn + yp * ci * cn, yp * si], axis=-1)


def sat_local(orb: OrbitSet, t_s, origin):
    """Satellite positions in the city's local ``(x_N, x_E, h)`` frame (..., ns, 3) m."""
    return ecef_to_local(sat_ecef(orb, t_s), origin)
