"""The Gaussian state shared by the mean-and-covariance estimators (EKF, UKF).

``GaussianState(x (n,), P (n, n), occupied (n_slots,))`` with ``n = nx (1 + n_slots)``: rows
``0:nx`` the current state, rows ``nx(1+s) : nx(2+s)`` clone slot ``s`` (stochastic cloning,
Roumeliotis & Burdick 2002; Sec. III.E). Its prior, clone, release and moments are the same for
every such estimator; :class:`GaussianEstimator` gives them to its subclasses, which add their
own ``predict`` and ``update`` (:mod:`urbannav.filters.ekf`, :mod:`urbannav.filters.ukf`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from urbannav.filters import linalg
from urbannav.filters.interface import Estimator


class GaussianState(NamedTuple):
    """``x (n,)``, ``P (n, n)`` with ``n = nx (1 + n_slots)``; ``occupied (n_slots,)`` bool marks
    slots that hold a live clone (its shape also fixes ``n_slots`` statically)."""

    x: jnp.ndarray
    P: jnp.ndarray
    occupied: jnp.ndarray


def n_slots(state) -> int:
    """Number of clone slots (static, from the shape of ``occupied``)."""
    return state.occupied.shape[0]


def block_size(state: GaussianState) -> int:
    """Size ``nx`` of one block (static)."""
    return state.x.shape[0] // (1 + n_slots(state))


def init(x0, P0, n_slots: int = 0) -> GaussianState:
    """Filter state with mean ``x0 (nx,)``, covariance ``P0 (nx, nx)`` and ``n_slots`` empty slots.

    Empty slots hold zeros with zero covariance (they carry no information until a clone).
    """
    x0 = jnp.asarray(x0)
    nx = x0.shape[0]
    P0 = linalg.prior_cov(P0, nx, x0.dtype)
    n = nx * (1 + n_slots)
    x = jnp.zeros((n,), x0.dtype).at[:nx].set(x0)
    P = jnp.zeros((n, n), x0.dtype).at[:nx, :nx].set(P0)
    return GaussianState(x, P, jnp.zeros((n_slots,), bool))


def mean_cov(state: GaussianState) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean ``(nx,)`` and covariance ``(nx, nx)`` of the current block."""
    nx = block_size(state)
    return state.x[:nx], state.P[:nx, :nx]


def clone(state: GaussianState, slot, do=True) -> GaussianState:
    """Copy the current block into clone slot ``slot`` when ``do`` (stochastic cloning).

    ``x_s ← x_c``; ``P[s, :] ← P[c, :]``, ``P[:, s] ← P[:, c]``, ``P[s, s] ← P[c, c]`` so that the
    cross-covariance of clone and current state is ``P_cc``. ``slot``: int (static or traced),
    ``do``: bool (static or traced), applied as a mask.
    """
    nx = block_size(state)
    s0 = jnp.asarray(linalg.block_start(nx, slot), jnp.int32)
    zero = jnp.int32(0)
    x_new = jax.lax.dynamic_update_slice(state.x, state.x[:nx], (s0,))
    # rows of the slot <- rows of the current block; then columns likewise (which also sets
    # the slot's own block to P_cc).
    P_new = jax.lax.dynamic_update_slice(state.P, state.P[:nx, :], (s0, zero))
    P_new = jax.lax.dynamic_update_slice(P_new, P_new[:, :nx], (zero, s0))
    do = jnp.asarray(do, bool)
    occ = state.occupied.at[slot].set(True)
    return GaussianState(
        jnp.where(do, x_new, state.x),
        jnp.where(do, P_new, state.P),
        jnp.where(do, occ, state.occupied),
    )


def release(state: GaussianState, slot, do=True) -> GaussianState:
    """Marginalise clone slot ``slot`` when ``do``: zero its mean, rows and columns of ``P``.

    For a Gaussian, marginalising a block is dropping it; zeroing keeps shapes static and leaves
    the joint distribution of the other blocks unchanged (the slot then carries no information).
    """
    nx = block_size(state)
    n = state.x.shape[0]
    s0 = linalg.block_start(nx, slot)
    keep = jnp.ones((n,), state.x.dtype)
    keep = jax.lax.dynamic_update_slice(
        keep, jnp.zeros((nx,), state.x.dtype), (jnp.asarray(s0, jnp.int32),)
    )
    do = jnp.asarray(do, bool)
    keep = jnp.where(do, keep, jnp.ones_like(keep))
    occ = jnp.where(do, state.occupied.at[slot].set(False), state.occupied)
    return GaussianState(state.x * keep, state.P * keep[:, None] * keep[None, :], occ)


class GaussianEstimator(Estimator):
    """An estimator whose state is a :class:`GaussianState`: the prior (drawn from
    ``N(x0, P0)`` as the paper does, Sec. III.E.1, or ``x0`` itself with ``draw_initial=False``,
    for tests against a closed-form Kalman filter), clone, release and moments."""

    def __init__(self, *, draw_initial: bool = True):
        self.draw_initial = bool(draw_initial)

    def init(self, key, x0, P0, n_slots: int = 0) -> GaussianState:
        x0 = jnp.asarray(x0)
        P0 = linalg.prior_cov(P0, x0.shape[0], x0.dtype)
        if self.draw_initial:
            x0 = x0 + linalg.cov_sqrt(P0) @ jax.random.normal(key, x0.shape, x0.dtype)
        return init(x0, P0, n_slots)

    def clone(self, state, slot) -> GaussianState:
        return clone(state, slot)

    def release(self, state, slot) -> GaussianState:
        return release(state, slot)

    def mean_cov(self, state) -> tuple[jnp.ndarray, jnp.ndarray]:
        return mean_cov(state)
