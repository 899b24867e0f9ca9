"""Extended Kalman filter with clone slots for delayed measurements (Sec. III.E.1, Eqs. 8-11).

State layout: ``x (n,)`` with ``n = nx * (1 + n_slots)``; rows ``0:nx`` are the current state
(``nx = 12`` for the aircraft, Eq. 1) and rows ``nx(1+s) : nx(2+s)`` hold clone slot ``s``
(stochastic cloning, Roumeliotis & Burdick; see :mod:`urbannav.filters.delayed`).

Predict (Eqs. 8-9), with ``f`` the discrete step (RK4 of the nonlinear model) and
``F = ∂f/∂x`` its Jacobian by forward-mode AD::

    x⁻_c = f(x_c, u),   x⁻_s = x_s                       (clones are not propagated)
    P⁻   = blkdiag(F, I) P blkdiag(F, I)ᵀ + blkdiag(Q, 0)

Update (Eqs. 10-11, Joseph form), ``H_a (m, n)`` the measurement matrix placed in the columns
of the block the measurement refers to (the current state, or a clone)::

    ν = z − H_a x⁻,   S = H_a P⁻ H_aᵀ + R,   K = P⁻ H_aᵀ S⁻¹
    x = x⁻ + K ν,     P = (I − K H_a) P⁻ (I − K H_a)ᵀ + K R Kᵀ   (then symmetrised)
    NIS = νᵀ S⁻¹ ν

With ``R = diag(σ²)`` (a ``sigma (m,)``, every sensor of the engine) the update is done as ``m``
sequential scalar updates (the default, :func:`sequential_update`), each a Joseph-form update
with ``H_j`` the ``j``-th row of the (prior-linearised) ``H`` and ``s_j = H_j P H_jᵀ + σ_j²``::

    c = P H_jᵀ,  k = c / s_j,  x ← x + k ν̃_j,  P ← P − k cᵀ − c kᵀ + s_j k kᵀ,
    ν̃_j = z_j − ẑ_j − H_j (x_b − x⁻_b)   (the innovation of component j after rows 1..j−1)

In exact arithmetic this equals the batch update above: with independent components, Bayes'
rule factorises over them, and ``Σ_j ν̃_j² / s_j = νᵀ S⁻¹ ν`` (the ``s_j`` and ``ν̃_j`` are the
``LDLᵀ`` factors of ``S`` and the forward-substituted innovation), so the NIS is the same too.
It needs no Cholesky factorisation and no small batched matrix products (about 6x cheaper on
CPU under ``vmap``, ``docs/performance.md``); the batch form (:func:`batch_update`) is kept for a
full ``R (m, m)`` and as the reference the tests compare with.

The update is masked by ``valid``: when it is False the state comes back unchanged and the
innovation and NIS are NaN. No Python branching on traced values.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from pydantic import BaseModel, ConfigDict

from urbannav.filters import linalg
from urbannav.filters.gaussian import (  # the EKF's state and its state-only operations
    GaussianEstimator,
    GaussianState,
    block_size,
)
from urbannav.filters.interface import UpdateInfo
from urbannav.measurement import MeasModel

#: the EKF's state is the shared Gaussian one
EKFState = GaussianState


def predict(state: EKFState, u, step_fn: Callable, Q) -> EKFState:
    """Propagate the current block through ``step_fn(x (nx,), u) -> x_next (nx,)`` (Eqs. 8-9).

    ``F = jacfwd(step_fn)`` at the current mean; clones held; ``Q (nx, nx)`` or its diagonal
    ``(nx,)`` added to the current block only (:func:`linalg.process_noise_cov`: a diagonal
    adds to the variances only). Returns the predicted state (covariance symmetrised). The
    engine's aircraft step (``sim.setup.process_steps``) carries its exact Jacobian as a
    ``custom_jvp`` (``vehicle.linearise``), so this ``jacfwd`` does not push 12 tangents through
    the model.
    """
    x, P = state.x, state.P
    nx = block_size(state)
    xc = x[:nx]

    def f(xx):
        y = step_fn(xx, u)
        return y, y

    F, x_next = jax.jacfwd(f, has_aux=True)(xc)
    F = F.astype(P.dtype)
    P = P.at[:nx, :].set(F @ P[:nx, :])
    P = P.at[:, :nx].set(P[:, :nx] @ F.T)
    P = P.at[:nx, :nx].add(linalg.process_noise_cov(Q, nx, P.dtype))
    x = x.at[:nx].set(x_next.astype(x.dtype))
    return state._replace(x=x, P=linalg.symmetrise(P))


def measurement_matrix(state, idx=None, H=None, slot=None) -> jnp.ndarray:
    """``H_a (m, n)``: ``H (m, nx)`` (or the selection of ``idx``) in the columns of ``slot``."""
    nx = block_size(state)
    n = state.x.shape[0]
    dtype = state.x.dtype
    if H is None:
        if idx is None:
            raise ValueError("give idx (tuple of state indices) or H (m, nx)")
        H = linalg.selection_matrix(tuple(int(i) for i in idx), nx, dtype)
    H = jnp.asarray(H, dtype)
    return linalg.place_columns(H, n, linalg.block_start(nx, slot))


def _split_obs(idx, R, H, sigma):
    """Accept ``idx`` or ``H`` (an array passed positionally as ``idx`` is taken as ``H``) and
    ``R`` or ``sigma`` (a 1-D array passed as ``R`` is taken as ``sigma``)."""
    if idx is not None and not isinstance(idx, tuple | list):
        H, idx = idx, None
    noise = R if R is not None else sigma
    if noise is None:
        raise ValueError("give R (m, m) or sigma (m,)")
    return idx, H, noise


def update(
    state: EKFState,
    z,
    idx=None,
    R=None,
    valid=True,
    slot=None,
    *,
    H=None,
    sigma=None,
    sequential: bool = True,
    loop: bool = False,
) -> tuple[EKFState, UpdateInfo]:
    """Joseph-form EKF update with measurement ``z (m,)`` (Eqs. 10-11).

    ``idx``: static tuple of measured state indices within a block, or ``H (m, nx)``.
    ``R (m, m)`` or ``sigma (m,)``. ``valid``: traced bool mask. ``slot``: ``None`` (measurement
    of the current state) or the clone slot ``s`` it refers to (int, static or traced).
    ``sequential`` (static): with a ``sigma (m,)``, do the ``m`` scalar updates of
    :func:`sequential_update` (default) instead of :func:`batch_update` (equal in exact arithmetic);
    ``loop`` (static): its rows through one loop body (:func:`sequential_update`).
    Returns ``(state, UpdateInfo(innovation (m,), nis ()))``.
    """
    idx, H, noise = _split_obs(idx, R, H, sigma)
    dtype = state.x.dtype
    nx = block_size(state)
    s0 = jnp.asarray(linalg.block_start(nx, slot), jnp.int32)
    xb = jax.lax.dynamic_slice(state.x, (s0,), (nx,))
    if H is None:
        if idx is None:
            raise ValueError("give idx (tuple of state indices) or H (m, nx)")
        sel = tuple(int(i) for i in idx)
        if sequential and jnp.ndim(noise) == 1:  # a selection needs no H (ẑ = x_b[idx])
            return sequential_update(state, z, None, None, noise, valid, s0, idx=sel, loop=loop)
        H = linalg.selection_matrix(sel, nx, dtype)
    H = jnp.asarray(H, dtype)
    zhat = H @ xb
    if sequential and jnp.ndim(noise) == 1:
        return sequential_update(state, z, zhat, H, noise, valid, s0, idx=idx, loop=loop)
    return batch_update(state, z, zhat, H, noise, valid, s0)


def _mask_inputs(z, zhat, valid, dtype):
    valid = jnp.asarray(valid, bool)
    zhat = jnp.asarray(zhat, dtype)
    # Invalid measurements may carry NaN; replace them so no NaN is ever computed.
    return jnp.where(valid, jnp.asarray(z, dtype), zhat), zhat, valid


def sequential_update(
    state: EKFState, z, zhat, H, sigma, valid, s0, idx=None, loop: bool = False
) -> tuple[EKFState, UpdateInfo]:
    """The update of Eqs. 10-11 with ``R = diag(sigma²)`` as ``m`` sequential scalar Joseph-form
    updates (module docstring; equal to :func:`batch_update` in exact arithmetic).

    ``zhat (m,)`` and ``H (m, nx)``: the predicted measurement and its Jacobian with respect to
    the block starting at row ``s0`` (int or traced), both at the prior mean (the EKF linearises
    once, so the scalar innovations are ``ν̃_j = z_j − ẑ_j − H_j (x_b − x⁻_b)``). ``idx``: the
    static selection ``H`` stands for, if it is one (then ``c = P[:, s0 + idx_j]``, no product;
    ``zhat`` and ``H`` may be None: ``ẑ = x_b[idx]``).
    Cost ``O(m n²)`` elementwise work, no factorisation. ``loop`` (static): the rows through one
    ``lax.scan`` body over the stacked ``(z_j, r_j, column_j)`` or ``(z_j, ẑ_j, r_j, H_j)``, in
    row order, the same arithmetic per row (one body's ops in the program instead of ``m``);
    default False, ``m`` unrolled bodies: XLA fuses the unrolled rows with their neighbours
    (the previous update's output, the symmetrisation) and those fused forms round differently,
    so the loop moves the last bits (``docs/performance.md``, tenth/eleventh session). Returns as
    :func:`batch_update`.
    """
    x, P = state.x, state.P
    dtype = x.dtype
    nx = block_size(state)
    n = x.shape[0]
    if zhat is None:  # a selection: ẑ = x_b[idx] (the product H x_b adds exact zeros only)
        zhat = jax.lax.dynamic_slice(x, (s0,), (nx,))[jnp.asarray(tuple(int(i) for i in idx))]
    z, zhat, valid = _mask_inputs(z, zhat, valid, dtype)
    sig = jnp.where(valid, jnp.asarray(sigma, dtype), jnp.ones_like(zhat))
    r = sig * sig
    H = None if idx is not None else jnp.asarray(H, dtype)
    xb0 = jax.lax.dynamic_slice(x, (s0,), (nx,))
    zero = jnp.int32(0)

    def row(carry, obs):
        """One scalar Joseph-form update (module docstring) with the ``j``-th row's
        ``(z_j, r_j, col_j)`` (selection: the state column measured) or ``(z_j, ẑ_j, r_j, H_j)``."""
        x, P, nis = carry
        if idx is not None:  # selection row: c = P e_col, H_j x_b = x[col]
            z_j, r_j, col = obs
            c = jax.lax.dynamic_slice(P, (zero, col), (n, 1))[:, 0]
            hc = jax.lax.dynamic_index_in_dim(c, col, keepdims=False)
            nu_j = z_j - jax.lax.dynamic_index_in_dim(x, col, keepdims=False)
        else:
            z_j, zhat_j, r_j, h = obs
            c = jax.lax.dynamic_slice(P, (zero, s0), (n, nx)) @ h  # (n,)
            hc = jax.lax.dynamic_slice(c, (s0,), (nx,)) @ h
            nu_j = z_j - zhat_j - h @ (jax.lax.dynamic_slice(x, (s0,), (nx,)) - xb0)
        s = hc + r_j
        k = c / s
        x = x + k * nu_j
        P = P - jnp.outer(k, c) - jnp.outer(c, k) + s * jnp.outer(k, k)
        return (x, P, nis + nu_j * nu_j / s), None

    carry = (x, P, jnp.zeros((), dtype))
    m = zhat.shape[0]
    if loop and m > 1:  # one loop body for every row, in row order
        if idx is not None:
            obs = (z, r, s0 + jnp.asarray(tuple(int(i) for i in idx), jnp.int32))
        else:
            obs = (z, zhat, r, H)
        carry = jax.lax.scan(row, carry, obs)[0]
    else:  # m bodies, unrolled
        for j in range(m):
            if idx is not None:
                obs_j = (z[j], r[j], s0 + int(idx[j]))
            else:
                obs_j = (z[j], zhat[j], r[j], H[j])
            carry = row(carry, obs_j)[0]
    x, P, nis = carry
    nu = z - zhat
    nan = jnp.asarray(jnp.nan, dtype)
    out = state._replace(
        x=jnp.where(valid, x, state.x), P=jnp.where(valid, linalg.symmetrise(P), state.P)
    )
    return out, UpdateInfo(jnp.where(valid, nu, nan), jnp.where(valid, nis, nan))


def batch_update(state: EKFState, z, zhat, H, noise, valid, s0) -> tuple[EKFState, UpdateInfo]:
    """The Joseph-form update of Eqs. 10-11 given the predicted measurement ``zhat (m,)`` and its
    Jacobian ``H (m, nx)`` with respect to the block that starts at row ``s0``, all ``m`` rows at
    once (Cholesky of ``S``); ``noise``: ``sigma (m,)`` or ``R (m, m)``."""
    x, P = state.x, state.P
    dtype = x.dtype
    nx = block_size(state)
    Rm = linalg.noise_cov(jnp.asarray(noise, dtype))
    z, zhat, valid = _mask_inputs(z, zhat, valid, dtype)
    Rm = jnp.where(valid, Rm, jnp.eye(Rm.shape[0], dtype=dtype))
    nu = z - zhat
    # H_a = [0 .. H .. 0] acts on the block at s0: P H_a^T = P[:, b] H^T.
    PHt = jax.lax.dynamic_slice(P, (jnp.int32(0), s0), (P.shape[0], nx)) @ H.T  # (n, m)
    S = linalg.symmetrise(
        jax.lax.dynamic_slice(PHt, (s0, jnp.int32(0)), (nx, H.shape[0])).T @ H.T + Rm
    )
    K = linalg.chol_solve_right(PHt, S)
    # Joseph form (I - K H_a) P (I - K H_a)^T + K R K^T, expanded with P H_a^T = PHt and
    # H_a P H_a^T + R = S: P - K PHt^T - PHt K^T + K S K^T  (O(n^2 m) instead of O(n^3)).
    KS = K @ S
    P_new = linalg.symmetrise(P - K @ PHt.T - PHt @ K.T + KS @ K.T)
    x_new = x + K @ nu
    nis = linalg.quad_inv(nu, S)
    nan = jnp.asarray(jnp.nan, dtype)
    out = state._replace(x=jnp.where(valid, x_new, x), P=jnp.where(valid, P_new, P))
    return out, UpdateInfo(jnp.where(valid, nu, nan), jnp.where(valid, nis, nan))


def update_model(
    state: EKFState,
    model: MeasModel,
    z,
    sigma,
    valid=True,
    slot=None,
    aux=None,
    *,
    sequential: bool = True,
    loop: bool = False,
) -> tuple[EKFState, UpdateInfo]:
    """EKF update with a :class:`~urbannav.filters.interface.MeasModel`: the linear selection
    path of :func:`update`, or ``h`` linearised at the block's mean, ``H = jacfwd(h)`` (Eq. 10
    with ``ν = z − h(x̂_b)``). ``sequential``, ``loop``: as in :func:`update`."""
    if model.linear and sequential and jnp.ndim(sigma) == 1:  # the engine's path: a selection
        s0 = jnp.asarray(linalg.block_start(block_size(state), slot), jnp.int32)
        sel = tuple(int(i) for i in model.idx)
        return sequential_update(state, z, None, None, sigma, valid, s0, idx=sel, loop=loop)
    if model.linear:
        return update(
            state,
            z,
            model.idx,
            sigma=sigma,
            valid=valid,
            slot=slot,
            sequential=sequential,
            loop=loop,
        )
    nx = block_size(state)
    s0 = jnp.asarray(linalg.block_start(nx, slot), jnp.int32)
    xb = jax.lax.dynamic_slice(state.x, (s0,), (nx,))
    zhat, H = model.jacobian(xb, aux)
    H = H.astype(state.x.dtype)
    if sequential and jnp.ndim(sigma) == 1:
        return sequential_update(state, z, zhat, H, sigma, valid, s0, loop=loop)
    return batch_update(state, z, zhat, H, sigma, valid, s0)


class Options(BaseModel):
    """``[filter]`` keys of the EKF: none beyond the common ones."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class EKF(GaussianEstimator):
    """The EKF (Eqs. 8-11) through the estimator interface."""

    kind = "ekf"
    #: default of ``row_loop`` (``benchmarks/closed_loop_compile.py --ekf-row-loop`` sets it)
    row_loop = False

    def __init__(
        self, *, draw_initial: bool = True, sequential: bool = True, row_loop: bool | None = None
    ):
        super().__init__(draw_initial=draw_initial)
        self.sequential = bool(sequential)
        self.row_loop = type(self).row_loop if row_loop is None else bool(row_loop)

    def predict(self, state, u, step_fn, Q, key=None):
        return predict(state, u, step_fn, Q)

    def update(self, state, model, z, sigma, valid=True, slot=None, key=None, aux=None):
        return update_model(
            state,
            model,
            z,
            sigma,
            valid,
            slot,
            aux,
            sequential=self.sequential,
            loop=self.row_loop,
        )


def build(
    options: Options | None = None,
    *,
    draw_initial: bool = True,
    sequential: bool = True,
    row_loop: bool | None = None,
) -> EKF:
    """The EKF as an :class:`~urbannav.filters.interface.Estimator`.

    ``draw_initial``: draw the initial estimate from ``N(x0, P0)`` as the paper does
    (Sec. III.E.1); False starts at ``x0`` (for tests against a closed-form Kalman filter).
    ``sequential``: scalar sequential updates for diagonal ``R`` (default; False: the batch
    form, equal in exact arithmetic, see the module docstring). ``row_loop``: the sequential
    rows through one loop body (fewer ops, last bits moved; default :attr:`EKF.row_loop`)."""
    return EKF(draw_initial=draw_initial, sequential=sequential, row_loop=row_loop)
