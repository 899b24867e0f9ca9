"""Measurement models for the filters (``urbannav.measurement.MeasModel``, nonlinear
``h(x, aux)``): the receiver fix (loose coupling) and between-satellite single-differenced
pseudoranges (tight coupling), both whitened so that the filter's diagonal ``sigma`` is 1.

Whitening: a measurement ``z = h(x) + v``, ``v ~ N(0, R)`` with ``R = L L^T`` (Cholesky) is
fused as ``L^-1 z = L^-1 h(x) + L^-1 v`` with ``cov(L^-1 v) = I``; the update is the same as
with the full ``R`` (the Kalman update is invariant under an invertible transform of z).

Loose: ``z = p_fix (3,)`` [x_N, x_E, h], ``R = P_fix[:3, :3]`` (the receiver's reported
covariance), ``h(x) = x[[x_N, x_E, h]]``; valid only with >= 4 satellites.

Tight: reference satellite ``r`` (the received one of highest elevation);
``z_i = rho_i - rho_r = |s_i - p| - |s_r - p| + (eps_i - eps_r)`` for the other received
satellites (the receiver clock cancels, no clock state), ``R = diag(sigma_i^2) + sigma_r^2 1 1^T``
on those rows. Static shape ``(ns,)``: rows of satellites not used (and the reference's row)
have ``z = h = 0`` and unit, uncorrelated noise, so they carry no information. Valid with
>= 2 received satellites (one difference).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from urbannav.gnss.receiver import Fix, reduced_range
from urbannav.states import XE, XN, H

POS_IDX = (XN, XE, H)


class LooseAux(NamedTuple):
    L_inv: jnp.ndarray  # (3, 3)


class TightAux(NamedTuple):
    sat_m: jnp.ndarray  # (ns, 3) local satellite positions
    ref: jnp.ndarray  # () int, reference satellite
    rows: jnp.ndarray  # (ns,) bool, differences used
    L_inv: jnp.ndarray  # (ns, ns)


def loose_measurement(fix: Fix):
    """``(z_w (3,), sigma (3,) ones, valid (), aux)`` for :func:`loose_h` from a fix."""
    R = fix.cov[:3, :3]
    R = jnp.where(fix.valid, R, jnp.eye(3, dtype=R.dtype))
    L_inv = jnp.linalg.inv(jnp.linalg.cholesky(R))
    z = L_inv @ fix.pos_m
    return z, jnp.ones(3, z.dtype), fix.valid, LooseAux(L_inv)


def loose_h(x, aux: LooseAux):
    """Whitened position measurement ``L^-1 x[[x_N, x_E, h]]`` (3,) of one state ``x (nx,)``."""
    return aux.L_inv @ x[jnp.asarray(POS_IDX)]


def tight_measurement(sat, rho, sigma_m, received, el_rad):
    """Single differences ``(z_w (ns,), sigma (ns,) ones, valid (), aux)`` for
    :func:`tight_h` (module doc); ``sat (ns, 3)``, the rest ``(ns,)``."""
    ns = rho.shape[0]
    ref = jnp.argmax(jnp.where(received, el_rad, -jnp.inf))
    rows = received & (jnp.arange(ns) != ref)
    s2 = jnp.asarray(sigma_m, rho.dtype) ** 2
    m = rows.astype(rho.dtype)
    R = jnp.diag(jnp.where(rows, s2, 1.0)) + s2[ref] * jnp.outer(m, m)
    L_inv = jnp.linalg.inv(jnp.linalg.cholesky(R))
    z = L_inv @ jnp.where(rows, rho - rho[ref], 0.0)
    return z, jnp.ones(ns, z.dtype), jnp.sum(rows) >= 1, TightAux(sat, ref, rows, L_inv)


def tight_h(x, aux: TightAux):
    """Whitened predicted single differences (ns,) of one state ``x (nx,)``."""
    p = x[jnp.asarray(POS_IDX)]
    r = jnp.linalg.norm(aux.sat_m - p[None, :], axis=-1)
    return aux.L_inv @ jnp.where(aux.rows, r - r[aux.ref], 0.0)


def tight_h_reduced(x, aux: TightAux):
    """:func:`tight_h` for reduced pseudoranges (``rho_i - |s_i|``, the sensor's, float32-safe):
    ``L^-1 (d_i - d_r)`` with ``d_i = |s_i - p| - |s_i|`` (:func:`~urbannav.gnss.receiver.reduced_range`);
    the constant ``|s_i| - |s_r|`` is in neither ``z`` nor ``h``, so the update is the same."""
    p = x[jnp.asarray(POS_IDX)]
    d = reduced_range(aux.sat_m, p)
    return aux.L_inv @ jnp.where(aux.rows, d - d[aux.ref], 0.0)


class GnssAux(NamedTuple):
    """What one GNSS acquisition hands to :func:`gnss_h`, for either coupling (``m`` rows):
    the satellites, the reference and the differences used (tight), the whitening ``L^-1``
    and ``tight``, the coupling as a (traced) bool. Loose: ``rows`` = the three position rows,
    ``L_inv = blockdiag(L^-1, I)``. One pytree for both, so that the coupling is traced data
    of one compiled program (issue 13)."""

    sat_m: jnp.ndarray  # (m, 3) local satellite positions
    ref: jnp.ndarray  # () int, reference satellite (tight)
    rows: jnp.ndarray  # (m,) bool, rows that carry information
    L_inv: jnp.ndarray  # (m, m)
    tight: jnp.ndarray  # () bool


def _pad_rows(sat, m: int):
    """``sat (ms, 3)`` padded to ``(m, 3)`` with copies of the first satellite (rows unused)."""
    ms = sat.shape[0]
    if ms >= m:
        return sat
    return jnp.concatenate([sat, jnp.broadcast_to(sat[:1], (m - ms, 3))], axis=0)


def loose_rows(fix: Fix, sat, m: int):
    """:func:`loose_measurement` in ``m >= 3`` rows: ``(z_w (m,), ones (m,), valid (), GnssAux)``
    with rows 3.. zero in ``z`` and ``h`` and unit, uncorrelated noise (no information)."""
    z3, _, valid, aux = loose_measurement(fix)
    dt = z3.dtype
    L_inv = jnp.eye(m, dtype=dt).at[:3, :3].set(aux.L_inv)
    z = jnp.zeros(m, dt).at[:3].set(z3)
    rows = jnp.arange(m) < 3
    out = GnssAux(_pad_rows(sat, m), jnp.asarray(0, jnp.int32), rows, L_inv,
                  jnp.asarray(False))  # fmt: skip
    return z, jnp.ones(m, dt), valid, out


def tight_rows(sat, rho, sigma_m, received, el_rad, m: int):
    """:func:`tight_measurement` of ``ms <= m`` satellites in ``m`` rows (padded rows unused):
    ``(z_w (m,), ones (m,), valid (), GnssAux)``."""
    ms = rho.shape[0]
    if ms < m:
        pad = m - ms
        sat = _pad_rows(sat, m)
        rho = jnp.concatenate([rho, jnp.zeros(pad, rho.dtype)])
        sigma_m = jnp.concatenate([jnp.asarray(sigma_m, rho.dtype), jnp.ones(pad, rho.dtype)])
        received = jnp.concatenate([received, jnp.zeros(pad, bool)])
        el_rad = jnp.concatenate([el_rad, jnp.full(pad, -jnp.pi, el_rad.dtype)])
    z, ones, valid, aux = tight_measurement(sat, rho, sigma_m, received, el_rad)
    out = GnssAux(aux.sat_m, aux.ref.astype(jnp.int32), aux.rows, aux.L_inv, jnp.asarray(True))
    return z, ones, valid, out


def gnss_h(x, aux: GnssAux):
    """Whitened GNSS measurement function ``(m,)`` of one state ``x (nx,)`` for either coupling:
    loose ``L^-1 [x_N, x_E, h, 0, ...]``, tight ``L^-1 (d_i - d_r)`` on the used rows with
    reduced ranges ``d_i = |s_i - p| - |s_i|`` (:func:`tight_h_reduced`), selected by
    ``aux.tight`` (both are evaluated: a select under ``vmap``; the tight one is ``m`` norms)."""
    p = x[jnp.asarray(POS_IDX)]
    m = aux.rows.shape[0]
    d = reduced_range(aux.sat_m, p)
    diff = jnp.where(aux.rows, d - d[aux.ref], 0.0)
    pos = jnp.zeros(m, p.dtype).at[:3].set(p)
    return aux.L_inv @ jnp.where(aux.tight, diff, pos)
