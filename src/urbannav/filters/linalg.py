"""Small linear-algebra helpers shared by the EKF, the UKF and the ENKF (pure JAX, dtype-generic).

All functions take and return arrays; none branch on traced values.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax
from jax.scipy.linalg import cho_factor, cho_solve


def symmetrise(P: jnp.ndarray) -> jnp.ndarray:
    """Return ``(P + Pᵀ) / 2`` for ``P`` of shape ``(..., n, n)``."""
    return 0.5 * (P + jnp.swapaxes(P, -1, -2))


def noise_cov(noise: jnp.ndarray) -> jnp.ndarray:
    """Measurement covariance ``R (m, m)`` from ``sigma (m,)`` (``R = diag(sigma²)``) or ``R`` itself.

    The kind is decided by ``ndim`` (static), so ``sigma (1,)`` and ``R (1, 1)`` are distinct.
    """
    noise = jnp.asarray(noise)
    if noise.ndim == 1:
        return jnp.diag(noise * noise)
    if noise.ndim == 2:
        return noise
    raise ValueError(f"measurement noise must be sigma (m,) or R (m, m), got shape {noise.shape}")


def process_noise_cov(Q, nx: int, dtype) -> jnp.ndarray:
    """Process-noise covariance ``(nx, nx)`` from ``Q (nx, nx)`` or its diagonal ``q (nx,)``.

    The two forms the estimator interface allows (:mod:`urbannav.filters.interface`):
    ``diag(q)`` for a 1-D ``q`` (so that ``P + Q`` adds ``q_i`` to the variances only), the
    matrix itself (cast to ``dtype``, no other arithmetic) for a 2-D one. The form is decided by
    ``ndim`` (static); another shape raises ValueError.
    """
    Q = jnp.asarray(Q, dtype)
    if Q.shape == (nx,):
        return jnp.diag(Q)
    if Q.shape == (nx, nx):
        return Q
    raise ValueError(f"process noise must be Q ({nx}, {nx}) or its diagonal ({nx},), got {Q.shape}")


def prior_cov(P0, nx: int, dtype) -> jnp.ndarray:
    """``P0`` as an ``(nx, nx)`` array of ``dtype``; another shape (e.g. a diagonal ``(nx,)``,
    which ``P.at[:nx, :nx].set`` would broadcast into every row) raises ValueError."""
    P0 = jnp.asarray(P0, dtype)
    if P0.shape != (nx, nx):
        raise ValueError(f"the prior covariance P0 must be ({nx}, {nx}), got {P0.shape}")
    return P0


def chol_solve_right(A: jnp.ndarray, S: jnp.ndarray) -> jnp.ndarray:
    """``A S⁻¹`` for symmetric positive-definite ``S (m, m)`` and ``A (n, m)`` (Cholesky)."""
    c = cho_factor(S, lower=True)
    return cho_solve(c, A.T).T


def quad_inv(y: jnp.ndarray, S: jnp.ndarray) -> jnp.ndarray:
    """``yᵀ S⁻¹ y`` for ``y (m,)`` and SPD ``S (m, m)`` (the NIS when ``y`` is an innovation)."""
    L = jnp.linalg.cholesky(S)
    w = lax.linalg.triangular_solve(L, y[:, None], left_side=True, lower=True)
    return jnp.sum(w * w)


def cov_sqrt(P: jnp.ndarray) -> jnp.ndarray:
    """Lower Cholesky factor ``L`` with ``L Lᵀ = P`` for a PSD ``P (n, n)``.

    A tiny diagonal jitter (relative, ``1e-12`` of the trace in float64, ``1e-7`` in float32) keeps
    singular but PSD matrices (e.g. a zero block of ``Q``) factorisable; zero rows stay ~zero.
    """
    P = symmetrise(jnp.asarray(P))
    n = P.shape[-1]
    eps = 1e-12 if P.dtype == jnp.float64 else 1e-7
    jitter = eps * (jnp.trace(P) / n + jnp.finfo(P.dtype).tiny)
    return jnp.linalg.cholesky(P + jitter * jnp.eye(n, dtype=P.dtype))


def block_start(nx: int, slot) -> int | jnp.ndarray:
    """First row of the block of state ``slot`` (``None``: current block, ``s``: clone slot ``s``).

    ``slot`` may be a Python int (static) or a traced integer scalar.
    """
    if slot is None:
        return 0
    return nx * (1 + slot)


def place_columns(H: jnp.ndarray, n: int, start) -> jnp.ndarray:
    """Embed ``H (m, nx)`` into ``(m, n)`` zeros at columns ``start : start + nx`` (start may be traced)."""
    m = H.shape[0]
    full = jnp.zeros((m, n), dtype=H.dtype)
    if isinstance(start, int):
        return full.at[:, start : start + H.shape[1]].set(H)
    return lax.dynamic_update_slice(
        full, H, (jnp.zeros((), jnp.int32), jnp.asarray(start, jnp.int32))
    )


def selection_matrix(idx: tuple[int, ...], nx: int, dtype) -> jnp.ndarray:
    """Selection ``H (m, nx)`` with ``H[j, idx[j]] = 1`` (Eq. 4 with a sensor measuring states ``idx``)."""
    H = jnp.zeros((len(idx), nx), dtype=dtype)
    return H.at[jnp.arange(len(idx)), jnp.asarray(idx)].set(1)
