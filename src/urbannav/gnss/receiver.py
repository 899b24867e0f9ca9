"""Pseudoranges and the receiver's fix: elevation-dependent noise, weighted least squares
with a fixed number of Gauss-Newton iterations, its covariance and the DOPs (JAX, static
shapes; satellites that are not received are masked rows).

Measurement (local frame, metres): for satellite ``i`` at ``s_i`` and receiver ``p`` with
clock bias ``b`` (metres, ``c dt``),
``rho_i = |s_i - p| + b + excess_i + eps_i``, ``eps_i ~ N(0, sigma_i^2)``, ``excess_i`` the
NLOS extra path (:mod:`urbannav.gnss.visibility`, 0 for line of sight).

Noise: ``sigma^2(el) = a^2 + b^2 / sin(el)`` (RTKLIB ``pntpos.c`` ``varerr``, T. Takasu,
RTKLIB 2.4.2 manual, Sec. E.6, with the EFACT factor folded into a and b). Defaults
``a = b = 3 m``: 4.2 m at zenith, 5.2 m at 30 deg, 8.0 m at 10 deg (single-frequency
code with broadcast ionosphere; the SPS signal-in-space error alone is about 1 m rms).
``sigma_model = "constant"`` is ``sigma = a``.

Fix: unknowns ``x = [p (3), b]``; rows ``g_i = [-u_i^T, 1]``, ``u_i = (s_i - p)/|s_i - p|``
(north, east, up, clock); weights ``w_i = m_i / sigma_i^2`` (``m_i`` the received mask);
Gauss-Newton ``x <- x + (G^T W G)^-1 G^T W (rho - h(x))`` for ``n_iter`` steps from ``x0``
(default the origin, zero clock: 6 steps converge from anywhere within ~1000 km to
float64 precision). Covariance ``P = (G^T W G)^-1`` (4 x 4, m^2) at the solution. DOPs from
the unweighted ``Q = (G^T M G)^-1``: ``GDOP = sqrt(tr Q)``, ``PDOP = sqrt(Q_NN + Q_EE + Q_UU)``,
``HDOP = sqrt(Q_NN + Q_EE)``, ``VDOP = sqrt(Q_UU)``, ``TDOP = sqrt(Q_bb)`` (Kaplan & Hegarty
2017, Sec. 11.2; gnss_lib_py ``utils/dop.py``). With ``n_used < 4`` the fix is not valid; its
arrays are then finite but meaningless (the normal matrix is regularised by ``I``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from urbannav.errors import InputError

SIGMA_MODELS = ("rtklib", "constant")


def sigma_el_m(el_rad, a_m: float = 3.0, b_m: float = 3.0, model: str = "rtklib"):
    """Pseudorange standard deviation (m) at elevation ``el_rad (...)`` (module doc)."""
    if model not in SIGMA_MODELS:
        raise InputError(f"sigma model must be one of {', '.join(SIGMA_MODELS)}",
                         field="sigma_model", value=model)  # fmt: skip
    el = jnp.asarray(el_rad)
    if model == "constant":
        return jnp.full_like(el, a_m)
    s = jnp.maximum(jnp.sin(el), 1e-3)
    return jnp.sqrt(a_m**2 + b_m**2 / s)


def geometric_range_m(sat, pos):
    """``|s_i - p|``: ``sat (..., ns, 3)``, ``pos (..., 3)`` -> ``(..., ns)``."""
    return jnp.linalg.norm(sat - pos[..., None, :], axis=-1)


def reduced_range(sat, pos):
    """``|s_i - p| - |s_i|`` (..., ns): the range minus the satellite's range from the origin,
    evaluated as ``(|p|^2 - 2 s_i . p) / (|s_i - p| + |s_i|)`` so that it keeps its precision
    in float32 (the ranges themselves, ~2e7 m, have a float32 spacing of 2 m). Pseudoranges
    reduced the same way, ``y_i = rho_i - |s_i|``, give the same fix and covariance as the
    full ones (the reduction is a known constant per satellite)."""
    p = pos[..., None, :]
    num = jnp.sum(p * p, axis=-1) - 2.0 * jnp.sum(sat * p, axis=-1)
    return num / (jnp.linalg.norm(sat - p, axis=-1) + jnp.linalg.norm(sat, axis=-1))


def pseudoranges(key, sat, pos, clock_m, sigma_m, excess_m=None):
    """Simulated pseudoranges ``(ns,)``: range + clock + NLOS excess + N(0, sigma^2)."""
    rho = geometric_range_m(sat, pos) + clock_m
    if excess_m is not None:
        rho = rho + excess_m
    return rho + sigma_m * jax.random.normal(key, rho.shape, rho.dtype)


def geometry_matrix(sat, pos):
    """Rows ``[-u_i^T, 1]`` (..., ns, 4) in (north, east, up, clock) order."""
    d = sat - pos[..., None, :]
    u = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    return jnp.concatenate([-u, jnp.ones_like(u[..., :1])], axis=-1)


class DOP(NamedTuple):
    gdop: jnp.ndarray
    pdop: jnp.ndarray
    hdop: jnp.ndarray
    vdop: jnp.ndarray
    tdop: jnp.ndarray


def _normal(G, w):
    n_used = jnp.sum(w > 0)
    valid = n_used >= 4
    M = G.T @ (w[:, None] * G)
    M = M + jnp.where(valid, 0.0, 1.0) * jnp.eye(4, dtype=G.dtype)
    return M, valid, n_used


def dop(G, mask):
    """DOPs from ``G (ns, 4)`` and the used-satellite mask ``(ns,)`` (module doc)."""
    M, valid, _ = _normal(G, jnp.asarray(mask, G.dtype))
    Q = jnp.linalg.inv(M)
    d = jnp.diagonal(Q)
    return DOP(
        gdop=jnp.sqrt(jnp.sum(d)),
        pdop=jnp.sqrt(d[0] + d[1] + d[2]),
        hdop=jnp.sqrt(d[0] + d[1]),
        vdop=jnp.sqrt(d[2]),
        tdop=jnp.sqrt(d[3]),
    )


class Fix(NamedTuple):
    """A receiver fix: ``pos_m (3,)`` (x_N, x_E, h), ``clock_m ()``, ``cov (4, 4)`` m^2 of
    ``[x_N, x_E, h, clock]``, ``dop`` (:class:`DOP`), ``n_used ()`` int, ``valid ()`` bool,
    ``resid_m (ns,)`` post-fit residuals (0 on masked rows)."""

    pos_m: jnp.ndarray
    clock_m: jnp.ndarray
    cov: jnp.ndarray
    dop: DOP
    n_used: jnp.ndarray
    valid: jnp.ndarray
    resid_m: jnp.ndarray

    @property
    def h_sigma_m(self):
        """Predicted horizontal error (DRMS) ``sqrt(P_NN + P_EE)``."""
        return jnp.sqrt(self.cov[..., 0, 0] + self.cov[..., 1, 1])


def wls_fix(sat, rho, sigma_m, mask, x0=None, n_iter: int = 6, reduced: bool = False) -> Fix:
    """Weighted least-squares position and clock from ``sat (ns, 3)``, ``rho (ns,)``,
    ``sigma_m (ns,)``, ``mask (ns,)`` bool (module doc); ``x0 (4,)`` the start
    ``[x_N, x_E, h, clock]`` (default zeros). ``reduced``: ``rho`` are reduced pseudoranges
    ``rho_i - |s_i|`` (:func:`reduced_range`; float32-safe, what the sensor uses); residuals
    in ``resid_m`` are then reduced ones too. One fix: ``vmap`` for batches."""
    rng = reduced_range if reduced else geometric_range_m
    dtype = jnp.result_type(sat.dtype, rho.dtype, jnp.float32)
    w = jnp.where(mask, 1.0 / jnp.asarray(sigma_m, dtype) ** 2, 0.0)
    x = jnp.zeros(4, dtype) if x0 is None else jnp.asarray(x0, dtype)

    def step(x, _):
        G = geometry_matrix(sat, x[:3])
        r = rho - (rng(sat, x[:3]) + x[3])
        r = jnp.where(mask, r, 0.0)
        M, _, _ = _normal(G, w)
        dx = jnp.linalg.solve(M, G.T @ (w * r))
        return x + dx, None

    x, _ = jax.lax.scan(step, x, None, length=n_iter)
    G = geometry_matrix(sat, x[:3])
    M, valid, n_used = _normal(G, w)
    cov = jnp.linalg.inv(M)
    resid = jnp.where(mask, rho - (rng(sat, x[:3]) + x[3]), 0.0)
    return Fix(x[:3], x[3], cov, dop(G, mask), n_used, valid, resid)


def predicted_error(sat, pos, sigma_m, mask, excess_m=None):
    """What the fix at ``pos`` would be, without noise: ``(cov (4, 4), bias (4,), DOP)``
    with ``bias = (G^T W G)^-1 G^T W excess`` the error the NLOS excess paths cause
    (first order; the clock row absorbs their common part)."""
    G = geometry_matrix(sat, pos)
    w = jnp.where(mask, 1.0 / sigma_m**2, 0.0)
    M, _, _ = _normal(G, w)
    cov = jnp.linalg.inv(M)
    ex = jnp.zeros_like(w) if excess_m is None else jnp.where(mask, excess_m, 0.0)
    bias = cov @ (G.T @ (w * ex))
    return cov, bias, dop(G, mask)
