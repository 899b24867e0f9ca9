"""Satellite positions from an almanac or a broadcast ephemeris: the IS-GPS-200 user algorithm
(Table 20-IV) in JAX, one propagation for both.

With ``A = sqrtA^2``, ``n = sqrt(mu / A^3) + Delta_n``, ``t_k = t - t_ref`` (seconds, across
weeks; ``t_ref`` = ``toa`` of an almanac, ``toe`` of an ephemeris):
``M_k = M0 + n t_k``; Kepler ``M_k = E_k - e sin E_k`` (Newton, fixed iterations);
``nu_k = atan2(sqrt(1 - e^2) sin E_k, cos E_k - e)``; ``Phi_k = nu_k + omega``;
``u_k = Phi_k + Cus sin 2 Phi_k + Cuc cos 2 Phi_k``,
``r_k = A (1 - e cos E_k) + Crs sin 2 Phi_k + Crc cos 2 Phi_k``,
``i_k = i0 + IDOT t_k + Cis sin 2 Phi_k + Cic cos 2 Phi_k``;
``x' = r_k cos u_k``, ``y' = r_k sin u_k``;
``Omega_k = Omega0 + (Omegadot - omega_E) t_k - omega_E t_ref,week`` (Earth rotation);
``X = x' cos Omega_k - y' cos i_k sin Omega_k``, ``Y = x' sin Omega_k + y' cos i_k cos Omega_k``,
``Z = y' sin i_k`` (ECEF at the time t, WGS-84).

An almanac (:func:`orbit_set`) has no ``Delta_n``, ``IDOT`` or harmonic terms: they are
exact zeros in its :class:`OrbitSet`, so that ``u_k = Phi_k``, ``r_k = A (1 - e cos E_k)``,
``i_k = i0`` bit for bit (adding ``0 * x`` is exact), the almanac form of Table 20-IV. A
broadcast record (:func:`ephemeris_orbit_set`, the records of
:mod:`urbannav.gnss.ephemeris`) fills them; with its system's ``mu`` (Galileo OS SIS ICD
Table 58 for Galileo) this is :func:`urbannav.gnss.ephemeris.eph_ecef` in JAX.

The phase terms are large (``n t_k`` grows by 12 rad a day), so :func:`orbit_set` and
:func:`ephemeris_orbit_set` add them up (and ``i0 + IDOT t_k``) at a scenario epoch in float64
NumPy; the jitted :func:`sat_ecef` then only adds ``n t``, ``IDOT t`` and
``(Omegadot - omega_E) t`` for ``t`` seconds after the epoch, which float32 handles (for t of
an hour, 1e-7 relative: metres at 26,000 km; use float64 for longer spans).

Positions are at the receive time t; the light time (~0.07 s) and the Earth's rotation during
it (Sagnac, up to ~30 m in range) are left out on both sides of the simulation (the simulated
pseudoranges and the receiver's solution use the same positions), so they cancel.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from urbannav.gnss.almanac import Almanac, check_epoch
from urbannav.gnss.ephemeris import GALILEO, MU_M3PS2, OMEGA_E, Ephemeris
from urbannav.gnss.frames import OMEGA_E_RADPS, SECONDS_PER_WEEK, ecef_to_local


class OrbitSet(NamedTuple):
    """Per-satellite orbit terms at a reference epoch (arrays ``(ns,)``; a pytree for jit).

    ``n_radps``: corrected mean motion ``n``; ``m_ref_rad``: mean anomaly at the epoch;
    ``node_ref_rad``: Earth-fixed longitude of the node at the epoch (IS-GPS-200 ``Omega_k``
    at ``t_k = epoch - t_ref``); ``node_rate_radps`` = ``Omegadot - omega_E``; ``i_rad``: the
    inclination at the epoch (``i0 + IDOT t_k``); ``healthy``: bool; ``i_rate_radps`` (IDOT)
    and the harmonic amplitudes ``c*``: zero for an almanac (module doc).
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
    i_rate_radps: jnp.ndarray
    cuc_rad: jnp.ndarray
    cus_rad: jnp.ndarray
    crc_m: jnp.ndarray
    crs_m: jnp.ndarray
    cic_rad: jnp.ndarray
    cis_rad: jnp.ndarray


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
    zero = np.zeros(np.shape(a))  # no Delta_n, IDOT or harmonic terms in an almanac
    return _orbits(dtype, a_m=a, e=alm.e, i_rad=alm.i0_rad, argp_rad=alm.argp_rad, n_radps=n,
                   m_ref_rad=m, node_ref_rad=node,
                   node_rate_radps=alm.omegadot_radps - OMEGA_E_RADPS, healthy=alm.health == 0,
                   i_rate_radps=zero, cuc_rad=zero, cus_rad=zero, crc_m=zero, crs_m=zero,
                   cic_rad=zero, cis_rad=zero)  # fmt: skip


def _orbits(dtype, **cols) -> OrbitSet:
    """An :class:`OrbitSet` of ``cols``; ``dtype`` None: NumPy float64 (set-up tables that the
    engine casts to its own dtype), else JAX arrays of ``dtype``; ``healthy`` stays bool."""
    f = (lambda x: np.asarray(x, float)) if dtype is None else (lambda x: jnp.asarray(x, dtype))
    b = np.asarray if dtype is None else jnp.asarray
    return OrbitSet(**{k: b(np.asarray(v, bool)) if k == "healthy" else f(v)
                       for k, v in cols.items()})  # fmt: skip


def ephemeris_orbit_set(eph: Ephemeris, epoch_gps_s: float, *, dtype=jnp.float64) -> OrbitSet:
    """Orbit terms of the broadcast records ``eph`` (one per satellite, e.g.
    :func:`urbannav.gnss.navfile.select_at_epoch`) at ``epoch_gps_s`` (GPS seconds; set-up,
    float64 sums): ``n = sqrt(mu / A^3) + Delta_n`` (``mu`` of the record's system), with
    ``t_k = epoch - toe``: ``M0 + n t_k``, ``i0 + IDOT t_k`` and
    ``Omega0 + (Omegadot - omega_E) t_k - omega_E toe`` (module doc). Healthy: ``health == 0``."""
    gal = np.asarray(eph.system) == GALILEO
    mu = np.where(gal, MU_M3PS2[GALILEO], MU_M3PS2[0])
    we = np.where(gal, OMEGA_E[GALILEO], OMEGA_E[0])
    a = np.asarray(eph.sqrt_a_sqrtm, float) ** 2
    n = np.sqrt(mu / a**3) + eph.delta_n_radps
    tk = float(epoch_gps_s) - eph.toe_gps_s
    m = _wrap(eph.m0_rad + n * tk)
    node = _wrap(eph.omega0_rad + (eph.omegadot_radps - we) * tk - we * eph.toe_s)
    return _orbits(dtype, a_m=a, e=eph.e, i_rad=eph.i0_rad + eph.idot_radps * tk,
                   argp_rad=eph.argp_rad, n_radps=n, m_ref_rad=m, node_ref_rad=node,
                   node_rate_radps=eph.omegadot_radps - we, healthy=np.asarray(eph.health) == 0,
                   i_rate_radps=eph.idot_radps, cuc_rad=eph.cuc_rad, cus_rad=eph.cus_rad,
                   crc_m=eph.crc_m, crs_m=eph.crs_m, cic_rad=eph.cic_rad,
                   cis_rad=eph.cis_rad)  # fmt: skip


def kepler_E(M, e, n_iter: int = 8):
    """Eccentric anomaly from ``M = E - e sin E`` by ``n_iter`` Newton steps from ``E = M``
    (quadratic convergence; e < 0.1 reaches float64 precision in 5)."""
    E = M
    for _ in range(n_iter):
        E = E - (E - e * jnp.sin(E) - M) / (1.0 - e * jnp.cos(E))
    return E


def sat_ecef(orb: OrbitSet, t_s):
    """ECEF positions (..., ns, 3) m at ``t_s`` (...) seconds after the epoch of ``orb`` (the
    full Table 20-IV algorithm of the module doc; an almanac's zero terms drop out exactly)."""
    t = jnp.asarray(t_s, orb.a_m.dtype)[..., None]
    M = orb.m_ref_rad + orb.n_radps * t
    E = kepler_E(M, orb.e)
    nu = jnp.arctan2(jnp.sqrt(1.0 - orb.e**2) * jnp.sin(E), jnp.cos(E) - orb.e)
    phi = nu + orb.argp_rad
    s2, c2 = jnp.sin(2.0 * phi), jnp.cos(2.0 * phi)
    u = phi + orb.cus_rad * s2 + orb.cuc_rad * c2
    r = orb.a_m * (1.0 - orb.e * jnp.cos(E)) + orb.crs_m * s2 + orb.crc_m * c2
    i = orb.i_rad + orb.i_rate_radps * t + orb.cis_rad * s2 + orb.cic_rad * c2
    xp, yp = r * jnp.cos(u), r * jnp.sin(u)
    node = orb.node_ref_rad + orb.node_rate_radps * t
    ci, si = jnp.cos(i), jnp.sin(i)
    cn, sn = jnp.cos(node), jnp.sin(node)
    return jnp.stack([xp * cn - yp * ci * sn, xp * sn + yp * ci * cn, yp * si], axis=-1)


def sat_local(orb: OrbitSet, t_s, origin):
    """Satellite positions in the city's local ``(x_N, x_E, h)`` frame (..., ns, 3) m."""
    return ecef_to_local(sat_ecef(orb, t_s), origin)
