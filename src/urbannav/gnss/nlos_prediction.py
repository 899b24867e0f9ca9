"""3D-mapping-aided NLOS prediction (issue 33, MODELS.md section 9: probabilistic visibility
around the prior, Groves and co-workers): the probability that each satellite's direct ray is
blocked by the city, given a prior position mean and covariance (JAX, static shapes; ``vmap``
over the points and the satellites, :func:`urbannav.gnss.visibility.ray_clear` as the ray test).

Points: ``p_j = mu + L o_j`` for a fixed set of offsets ``o_j`` in standard deviations
(:func:`grid_offsets`: the ``levels^3`` grid of ``{-k .. k}`` per axis, default 27 points at
``-k, 0, +k``; or :func:`sigma_point_offsets`: ``mu`` and ``mu +- k`` along each axis),
``L = V diag(sqrt(max(lambda, 0)))`` from the eigen-decomposition ``Sigma = V diag(lambda)
V^T`` (so a zero covariance puts every point exactly at ``mu``; no Cholesky jitter).

Per satellite ``i`` at local position ``s_i`` and point ``p_j``: the exact direction
``u_ij = (s_i - p_j) / |s_i - p_j|`` (as :func:`~urbannav.gnss.visibility.visibility`), blocked
``b_ij = not ray_clear(p_j, u_ij)`` (a non-climbing ray counts as blocked). Points inside a
building (below its roof) cannot be the receiver's and are left out:
``P(blocked_i) = sum_j w_j b_ij / sum_j w_j``, ``w_j = 1`` outside, 0 inside; when every point
is inside, all count and an inside point blocks every satellite (the truth's "receives
nothing"). At zero covariance this is exactly the truth's ``not los`` for the satellites above
the mask (and 1 inside a building). The weights are equal (a grid or sigma-point set used as
a coarse sample of the prior, not a quadrature of its density).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.frames import az_el
from urbannav.gnss.visibility import Scene, inside_building, ray_clear


def grid_offsets(k_sigma: float = 1.0, levels: int = 3, dims: int = 3) -> np.ndarray:
    """``(levels^dims, 3)`` offsets in standard deviations: the grid of ``levels`` values
    ``linspace(-k, k)`` on the first ``dims`` axes (2: horizontal only), 0 on the others."""
    if not (np.isfinite(k_sigma) and k_sigma > 0):
        raise InputError("k_sigma must be > 0", field="k_sigma", value=k_sigma)
    if int(levels) < 1 or int(dims) not in (1, 2, 3):
        raise InputError("levels must be >= 1 and dims 1, 2 or 3", field="levels",
                         value=(levels, dims))  # fmt: skip
    v = np.linspace(-k_sigma, k_sigma, int(levels)) if levels > 1 else np.zeros(1)
    g = np.stack(np.meshgrid(*[v] * int(dims), indexing="ij"), -1).reshape(-1, int(dims))
    return np.concatenate([g, np.zeros((g.shape[0], 3 - int(dims)))], axis=1)


def sigma_point_offsets(k_sigma: float = float(np.sqrt(3.0))) -> np.ndarray:
    """``(7, 3)``: the centre and ``+- k`` along each axis (the unscented set's positions)."""
    if not (np.isfinite(k_sigma) and k_sigma > 0):
        raise InputError("k_sigma must be > 0", field="k_sigma", value=k_sigma)
    e = np.eye(3) * k_sigma
    return np.concatenate([np.zeros((1, 3)), e, -e], axis=0)


class NlosPrediction(NamedTuple):
    """``p_blocked (ns,)``: probability the direct ray is blocked; ``above_mask (ns,)`` at the
    mean; ``n_outside ()``: points outside every building; ``points_m (m, 3)``."""

    p_blocked: jnp.ndarray
    above_mask: jnp.ndarray
    n_outside: jnp.ndarray
    points_m: jnp.ndarray


def cov_sqrt(cov):
    """``L (3, 3)`` with ``L L^T = cov`` from the eigen-decomposition (exactly 0 for 0)."""
    lam, V = jnp.linalg.eigh(0.5 * (cov + cov.T))
    return V * jnp.sqrt(jnp.maximum(lam, 0.0))[None, :]


def nlos_probability(scene: Scene, mean, cov, sat, offsets, *, mask_deg: float = 10.0):
    """:class:`NlosPrediction` of the satellites at local positions ``sat (ns, 3)`` around the
    prior ``mean (3,)``, ``cov (3, 3)`` with the offsets ``offsets (m, 3)`` (module doc)."""
    mean = jnp.asarray(mean)
    dt = mean.dtype
    off = jnp.asarray(offsets, dt)
    pts = mean[None, :] + off @ cov_sqrt(jnp.asarray(cov, dt)).T

    def at_point(p):
        d = jnp.asarray(sat, dt) - p[None, :]
        u = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        clear = jax.vmap(lambda uu: ray_clear(scene, p, uu))(u) & (u[:, 2] > 0)
        return ~clear, inside_building(scene, p)

    blocked, inside = jax.vmap(at_point)(pts)  # (m, ns), (m,)
    n_out = jnp.sum(~inside)
    w = jnp.where(n_out > 0, (~inside).astype(dt), jnp.ones_like(inside, dt))
    b = (blocked | inside[:, None]).astype(dt)
    p = jnp.sum(w[:, None] * b, axis=0) / jnp.sum(w)
    d0 = jnp.asarray(sat, dt) - mean[None, :]
    _, el = az_el(d0 / jnp.linalg.norm(d0, axis=-1, keepdims=True))
    above = el > jnp.deg2rad(jnp.asarray(mask_deg, dt))
    return NlosPrediction(p, above, n_out, pts)


#: the 27 points around the prior at which :func:`mitigate` tests each ray: the grid of
#: ``{-1, 0, 1}`` standard deviations per axis (:func:`grid_offsets`)
PRIOR_OFFSETS = grid_offsets(1.0, 3, 3)
MITIGATION_MODES = ("none", "3dma-exclude", "3dma-weight")


def mitigate(scene: Scene, sat, received, nlos, sigma_m, mode, nlos_sigma_m, mask_deg, mu, cov):
    """3D-mapping-aided NLOS handling of one acquisition (issue 33; MODELS.md section 9):
    ``(used (ns,), sigma (ns,), (mitigated NLOS, mitigated LOS))``.

    From the prior position ``N(mu (3,), cov (3, 3))`` the probability ``p_i`` that satellite
    ``i`` (at ``sat (ns, 3)``) is blocked is the fraction of the 27 points ``mu + L o_j``
    (``PRIOR_OFFSETS``, ``L L^T = cov``) at which the city blocks its ray
    (:func:`nlos_probability`). ``mode`` (int, traced: the index in ``MITIGATION_MODES``):
    ``3dma-exclude`` drops a ``received`` satellite with ``p_i > 0.5``; ``3dma-weight``
    inflates its sigma, ``sigma_i'^2 = sigma_i^2 + p_i nlos_sigma_m^2``; ``none`` changes
    nothing. Counted (received, ``p_i > 0.5``, a mode other than none), against the truth's
    ``nlos (ns,)``: those truly NLOS and those truly LOS (falsely taken for NLOS)."""
    dtype = jnp.asarray(sigma_m).dtype
    pb = nlos_probability(scene, mu, cov, sat, PRIOR_OFFSETS, mask_deg=mask_deg).p_blocked
    pb = pb.astype(dtype)
    predicted = received & (pb > 0.5) & (mode != 0)
    used = jnp.where(mode == 1, received & ~predicted, received)
    inflated = jnp.sqrt(sigma_m * sigma_m + pb * nlos_sigma_m * nlos_sigma_m)
    sig = jnp.where(mode == 2, inflated, sigma_m).astype(dtype)
    counts = (jnp.sum(predicted & nlos).astype(dtype), jnp.sum(predicted & ~nlos).astype(dtype))
    return used, sig, counts
