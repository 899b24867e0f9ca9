"""Ensemble Kalman filter with clone slots (Sec. III.E.2, Eqs. 12-18; Appendix B, Eqs. B1-B2).

Struct-of-arrays layout: the ensemble is ``X (n, M)``, one column per member, ``n = nx (1 +
n_slots)``: rows ``0:nx`` the current state, rows ``nx(1+s) : nx(2+s)`` clone slot ``s``.

Forecast (Eq. 13): ``x_c^i ← f(x_c^i, u) + w^i``, ``w^i ~ N(0, Q)``; clones are held.

Mean and covariance (Eqs. 14-16): ``x̂ = X 1/M``, ``E = X − x̂ 1ᵀ``, ``P = E Eᵀ / (M − 1)``.

Analysis (Eqs. 17-18, perturbed observations after Gillijns et al. 2006), measurement matrix
``H_a (m, n)`` placed on the block the measurement refers to:

* ``variant="paper"`` (default, Appendix B): predicted measurements ``z^i = H_a x^i + v^i``,
  ``v^i ~ N(0, R)``; ``P_xz = E [z^i − z̄] / (M−1)`` (B1), ``P_zz = [z^i − z̄][z^i − z̄]ᵀ/(M−1)``
  (B2), ``K = P_xz P_zz⁻¹``, ``x^i ← x^i + K (z − z^i)`` (Eq. 17, ``N^i = z − z^i``).
* ``variant="exact-r"`` (Burgers, van Leeuwen & Evensen 1998): ``P_xz = E (H_a E)ᵀ/(M−1)``,
  ``P_zz = H_a E (H_a E)ᵀ/(M−1) + R``, ``x^i ← x^i + K (z + v^i − v̄ − H_a x^i)``.
* ``variant="sqrt"``: deterministic serial square-root filter (Whitaker & Hamill 2002) on the
  whitened measurement ``L⁻¹ z`` (``L Lᵀ = R``): for each scalar, mean ``x̄ += k (z_j − h̄_j)``,
  anomalies ``E −= α k (h_j − h̄_j)`` with ``α = 1/(1 + √(1/(s²+1)))``. No random numbers.

Optional multiplicative inflation ``λ`` scales the prior anomalies: ``E ← λ E``. Optional
localisation ``gain_mask (n,)`` zeroes the gain rows of states a measurement may not update
(``K ← diag(mask) K``): the cure for the collapse that sample correlations of order
``1/sqrt(M)`` cause in states no sensor measures (see ``docs/sweeps.md``).
Every analysis is masked by ``valid`` (unchanged ensemble, NaN innovation/NIS when False).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from pydantic import BaseModel, ConfigDict, Field, model_validator

from urbannav.errors import InputError
from urbannav.filters import linalg
from urbannav.filters.interface import Estimator, UpdateInfo
from urbannav.filters.threefry import standard_normal
from urbannav.measurement import MeasModel

VARIANTS = ("paper", "exact-r", "sqrt")


class EnKFState(NamedTuple):
    """``X (n, M)`` ensemble, ``n = nx (1 + n_slots)``; ``occupied (n_slots,)`` bool (live clones)."""

    X: jnp.ndarray
    occupied: jnp.ndarray


class AnalysisInfo(NamedTuple):
    """``innovation (m,)`` = ``z − mean(H_a x^i)``, scalar ``nis`` (with the variant's ``P_zz``),
    and the ensemble gain ``K (n, m)`` (B1-B2); NaN when not valid."""

    innovation: jnp.ndarray
    nis: jnp.ndarray
    K: jnp.ndarray


def n_slots(state: EnKFState) -> int:
    """Number of clone slots (static)."""
    return state.occupied.shape[0]


def block_size(state: EnKFState) -> int:
    """Size ``nx`` of one block (static)."""
    return state.X.shape[0] // (1 + n_slots(state))


def n_members(state: EnKFState) -> int:
    """Ensemble size ``M`` (static)."""
    return state.X.shape[1]


def init(key, x0, P0, M: int, n_slots: int = 0) -> EnKFState:
    """Draw ``M`` members of the current block from ``N(x0 (nx,), P0 (nx, nx))`` (Sec. III.E.2).

    Slots start as zeros (empty). dtype follows ``x0``.
    """
    x0 = jnp.asarray(x0)
    nx = x0.shape[0]
    L = linalg.cov_sqrt(linalg.prior_cov(P0, nx, x0.dtype))
    Xc = x0[:, None] + L @ standard_normal(key, (nx, M), x0.dtype)
    X = jnp.zeros((nx * (1 + n_slots), M), x0.dtype).at[:nx].set(Xc)
    return EnKFState(X, jnp.zeros((n_slots,), bool))


def process_noise(key, Q, nx: int, M: int, dtype) -> jnp.ndarray:
    """``W (nx, M)`` with columns ``~ N(0, Q)``; ``Q (nx, nx)`` or its diagonal ``(nx,)``
    (another shape raises ValueError)."""
    Q = jnp.asarray(Q, dtype)
    if Q.shape not in ((nx,), (nx, nx)):
        raise ValueError(
            f"process noise must be Q ({nx}, {nx}) or its diagonal ({nx},), got {Q.shape}"
        )
    N = standard_normal(key, (nx, M), dtype)
    if Q.ndim == 1:
        return jnp.sqrt(Q)[:, None] * N
    return linalg.cov_sqrt(Q) @ N


def forecast(state: EnKFState, u, step_fn: Callable, Q, key) -> EnKFState:
    """Eq. 13: ``vmap(step_fn, in_axes=(1, None), out_axes=1)`` over members plus ``N(0, Q)``.

    ``Q (nx, nx)`` or its diagonal ``(nx,)``; noise on the current block only, clones held.
    """
    X = state.X
    nx, M = block_size(state), n_members(state)
    Xc = jax.vmap(step_fn, in_axes=(1, None), out_axes=1)(X[:nx], u).astype(X.dtype)
    Xc = Xc + process_noise(key, Q, nx, M, X.dtype)
    return state._replace(X=X.at[:nx].set(Xc))


def mean_cov(state: EnKFState) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Eqs. 14-16 on the current block: ``x̂ (nx,)``, ``P (nx, nx)`` (divisor ``M − 1``)."""
    nx, M = block_size(state), n_members(state)
    Xc = state.X[:nx]
    xm = jnp.mean(Xc, axis=1)
    E = Xc - xm[:, None]
    return xm, linalg.symmetrise(E @ E.T / (M - 1))


def mean_std(state: EnKFState) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and standard deviation ``(nx,)`` of the current block (cheaper than ``mean_cov``)."""
    nx, M = block_size(state), n_members(state)
    Xc = state.X[:nx]
    xm = jnp.mean(Xc, axis=1)
    E = Xc - xm[:, None]
    return xm, jnp.sqrt(jnp.sum(E * E, axis=1) / (M - 1))


def full_mean_cov(state: EnKFState) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean ``(n,)`` and covariance ``(n, n)`` of the whole augmented ensemble (clones included)."""
    M = n_members(state)
    xm = jnp.mean(state.X, axis=1)
    E = state.X - xm[:, None]
    return xm, linalg.symmetrise(E @ E.T / (M - 1))


def _split_obs(idx, R, H, sigma, h=None):
    if idx is not None and not isinstance(idx, tuple | list):
        H, idx = idx, None
    noise = R if R is not None else sigma
    if noise is None:
        raise ValueError("give R (m, m) or sigma (m,)")
    if idx is None and H is None and h is None:
        raise ValueError("give idx (tuple of state indices), H (m, nx) or h(x, aux)")
    return idx, H, noise


def _predicted(state: EnKFState, X, idx, H, slot, h=None, aux=None) -> jnp.ndarray:
    """``H_a X`` of shape ``(m, M)``: ``H`` (or the rows ``idx``) applied to the block ``slot``;
    with a nonlinear ``h(x (nx,), aux) -> (m,)``, ``h`` of each member's block."""
    nx, M = block_size(state), n_members(state)
    start = linalg.block_start(nx, slot)
    if isinstance(start, int):
        Xb = X[start : start + nx]
    else:
        Xb = lax.dynamic_slice(X, (jnp.asarray(start, jnp.int32), jnp.int32(0)), (nx, M))
    if h is not None:
        return jax.vmap(lambda xb: h(xb, aux), in_axes=1, out_axes=1)(Xb).astype(X.dtype)
    if H is None:
        return Xb[jnp.asarray(tuple(int(i) for i in idx))]
    return jnp.asarray(H, X.dtype) @ Xb


def _perturbations(key, Rm, sig, M: int, dtype) -> jnp.ndarray:
    """``V (m, M)`` with columns ``~ N(0, R)``: ``sig[:, None] N`` for ``R = diag(sig²)`` (no
    factorisation, no matmul), else ``chol(R) N``."""
    m = Rm.shape[0]
    N = standard_normal(key, (m, M), dtype)
    if sig is not None:
        return sig[:, None] * N
    return linalg.cov_sqrt(Rm) @ N


def _gain_parts(state, X, z, idx, H, Rm, key, slot, variant, sig=None, h=None, aux=None):
    """Return ``(K (n, m), N (m, M) member innovations, nu (m,), S (m, m))`` for stochastic variants."""
    M = X.shape[1]
    E = X - jnp.mean(X, axis=1, keepdims=True)
    HX = _predicted(state, X, idx, H, slot, h, aux)
    V = _perturbations(key, Rm, sig, M, X.dtype)
    if variant == "paper":
        Zi = HX + V
        Ez = Zi - jnp.mean(Zi, axis=1, keepdims=True)
        Pxz = E @ Ez.T / (M - 1)  # B1
        Pzz = linalg.symmetrise(Ez @ Ez.T / (M - 1))  # B2
        Nmem = z[:, None] - Zi  # Eq. 17's N^i
    elif variant == "exact-r":
        Eh = HX - jnp.mean(HX, axis=1, keepdims=True)
        Pxz = E @ Eh.T / (M - 1)
        Pzz = linalg.symmetrise(Eh @ Eh.T / (M - 1) + Rm)
        Vc = V - jnp.mean(V, axis=1, keepdims=True)
        Nmem = z[:, None] + Vc - HX
    else:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    K = linalg.chol_solve_right(Pxz, Pzz)
    nu = z - jnp.mean(HX, axis=1)
    return K, Nmem, nu, Pzz


def _sqrt_analysis(state, X, z, idx, H, Rm, slot, h=None, aux=None):
    """Serial square-root analysis on the whitened measurement (see module doc)."""
    M = X.shape[1]
    n = X.shape[0]
    m = Rm.shape[0]
    L = linalg.cov_sqrt(Rm)
    HX = _predicted(state, X, idx, H, slot, h, aux)
    Eh0 = HX - jnp.mean(HX, axis=1, keepdims=True)
    E0 = X - jnp.mean(X, axis=1, keepdims=True)
    Pzz = linalg.symmetrise(Eh0 @ Eh0.T / (M - 1) + Rm)
    K = linalg.chol_solve_right(E0 @ Eh0.T / (M - 1), Pzz)
    nu = z - jnp.mean(HX, axis=1)

    def tri(b):
        return lax.linalg.triangular_solve(L, b, left_side=True, lower=True)

    # Augmented ensemble: state rows, then whitened predicted measurements.
    Y = jnp.concatenate([X, tri(HX)], axis=0)
    zw = tri(z[:, None])[:, 0]
    ym = jnp.mean(Y, axis=1)
    A = Y - ym[:, None]
    for j in range(m):  # m is static and small
        ha = A[n + j]
        s2 = jnp.dot(ha, ha) / (M - 1)
        k = A @ ha / (M - 1) / (s2 + 1)
        alpha = 1.0 / (1.0 + jnp.sqrt(1.0 / (s2 + 1)))
        ym = ym + k * (zw[j] - ym[n + j])
        A = A - alpha * k[:, None] * ha[None, :]
    return ym[:n, None] + A[:n], K, nu, Pzz


def analysis(
    state: EnKFState,
    z,
    idx=None,
    R=None,
    valid=True,
    key=None,
    slot=None,
    variant: str = "paper",
    *,
    H=None,
    sigma=None,
    inflation: float = 1.0,
    gain_mask=None,
    h=None,
    aux=None,
) -> tuple[EnKFState, AnalysisInfo]:
    """Analysis step (Eqs. 17-18, B1-B2) with measurement ``z (m,)``.

    ``idx`` static tuple of measured indices within a block or ``H (m, nx)``; ``R (m, m)`` or
    ``sigma (m,)``; ``valid`` traced bool; ``key`` PRNG key (unused by ``"sqrt"``); ``slot``
    None or clone slot (int, static or traced); ``variant`` in ``VARIANTS`` (static);
    ``inflation`` multiplicative factor on the prior anomalies (1 = none); ``gain_mask``
    ``(n,)`` 0/1 per augmented row (localisation: rows with 0 are not updated, ``K <- diag(mask)
    K``; stochastic variants only); ``h(x (nx,), aux) -> (m,)`` a nonlinear measurement
    function applied member by member instead of ``idx``/``H`` (``aux`` passed through).
    Returns ``(state, AnalysisInfo(innovation (m,), nis (), K (n, m)))``.
    """
    idx, H, noise = _split_obs(idx, R, H, sigma, h)
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    X = state.X
    dtype = X.dtype
    valid = jnp.asarray(valid, bool)
    noise = jnp.asarray(noise, dtype)
    Rm = linalg.noise_cov(noise)
    m = Rm.shape[0]
    Rm = jnp.where(valid, Rm, jnp.eye(m, dtype=dtype))
    sig = jnp.where(valid, noise, jnp.ones_like(noise)) if noise.ndim == 1 else None
    if inflation != 1.0:
        xm = jnp.mean(X, axis=1, keepdims=True)
        X = xm + jnp.asarray(inflation, dtype) * (X - xm)
    z = jnp.asarray(z, dtype)
    z = jnp.where(valid, z, jnp.zeros_like(z))
    if variant == "sqrt":
        if gain_mask is not None:
            raise ValueError("gain_mask (localisation) needs a stochastic variant")
        X_new, K, nu, S = _sqrt_analysis(state, X, z, idx, H, Rm, slot, h, aux)
    else:
        if key is None:
            raise ValueError(f"variant {variant!r} needs a PRNG key")
        K, Nmem, nu, S = _gain_parts(state, X, z, idx, H, Rm, key, slot, variant, sig, h, aux)
        if gain_mask is not None:
            K = K * jnp.asarray(gain_mask, dtype)[:, None]
        X_new = X + K @ Nmem
    nis = linalg.quad_inv(nu, S)
    nan = jnp.asarray(jnp.nan, dtype)
    out = state._replace(X=jnp.where(valid, X_new, state.X))
    return out, AnalysisInfo(
        jnp.where(valid, nu, nan), jnp.where(valid, nis, nan), jnp.where(valid, K, nan)
    )


def gain(
    state: EnKFState,
    idx=None,
    R=None,
    key=None,
    slot=None,
    variant: str = "paper",
    *,
    H=None,
    sigma=None,
) -> jnp.ndarray:
    """Ensemble gain ``K (n, m)`` of the analysis (B1-B2 for ``"paper"``) without updating.

    For ``"sqrt"`` the gain is ``P_xz (cov(H_a x) + R)⁻¹`` (the same as ``"exact-r"``).
    """
    idx, H, noise = _split_obs(idx, R, H, sigma)
    X = state.X
    noise = jnp.asarray(noise, X.dtype)
    Rm = linalg.noise_cov(noise)
    m = Rm.shape[0]
    z = jnp.zeros((m,), X.dtype)
    if variant == "sqrt":
        return _sqrt_analysis(state, X, z, idx, H, Rm, slot)[1]
    sig = noise if noise.ndim == 1 else None
    return _gain_parts(state, X, z, idx, H, Rm, key, slot, variant, sig)[0]


def closed_form_gain(state: EnKFState, idx=None, R=None, slot=None, *, H=None, sigma=None, P=None):
    """Closed-form gain ``K = P H_aᵀ (H_a P H_aᵀ + R)⁻¹ (n, m)`` (Eq. 10's ``K_k``).

    ``P (n, n)`` defaults to the ensemble's own sample covariance (Eq. 16 on the augmented state);
    pass another (e.g. an EKF's) to compare against it. For Appendix B's study
    ``‖K_closed − K_ens‖_F``.
    """
    idx, H, noise = _split_obs(idx, R, H, sigma)
    X = state.X
    nx = block_size(state)
    n = X.shape[0]
    if P is None:
        P = full_mean_cov(state)[1]
    if H is None:
        H = linalg.selection_matrix(tuple(int(i) for i in idx), nx, X.dtype)
    Ha = linalg.place_columns(jnp.asarray(H, X.dtype), n, linalg.block_start(nx, slot))
    Rm = linalg.noise_cov(jnp.asarray(noise, X.dtype))
    PHt = P @ Ha.T
    return linalg.chol_solve_right(PHt, linalg.symmetrise(Ha @ PHt + Rm))


def clone(state: EnKFState, slot, do=True) -> EnKFState:
    """Every member copies its current block into clone slot ``slot`` when ``do`` (mask).

    The sample cross-covariance of clone and current state is then the current block's.
    """
    nx = block_size(state)
    s0 = jnp.asarray(linalg.block_start(nx, slot), jnp.int32)
    X_new = lax.dynamic_update_slice(state.X, state.X[:nx], (s0, jnp.int32(0)))
    do = jnp.asarray(do, bool)
    return EnKFState(
        jnp.where(do, X_new, state.X),
        jnp.where(do, state.occupied.at[slot].set(True), state.occupied),
    )


def release(state: EnKFState, slot, do=True) -> EnKFState:
    """Marginalise clone slot ``slot``: mark it free. The members keep their stale clone values,
    which nothing reads until the next :func:`clone` overwrites them (marginalising an ensemble
    block is ignoring its rows)."""
    do = jnp.asarray(do, bool)
    return state._replace(
        occupied=jnp.where(do, state.occupied.at[slot].set(False), state.occupied)
    )


# ----------------------------------------------------------------------------- the interface
class Options(BaseModel):
    """``[filter]`` keys of the ENKF (Sec. III.E.2, Table 7)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    particles: int = Field(1000, ge=2, description="ensemble members (ENKF)")
    enkf_variant: Literal["paper", "exact-r", "sqrt"] = Field(
        "paper",
        description="ENKF analysis: paper = sample P_zz of perturbed observations (Eqs. B1-B2); "
        "exact-r = P_zz with the exact R; sqrt = deterministic serial square-root filter",
    )
    inflation: float = Field(1.0, ge=1.0, description="ENKF multiplicative ensemble inflation")
    localization: Literal["none", "position"] = Field(
        "none",
        description="ENKF: 'position': sensors that measure no horizontal position may not "
        "update x_N, x_E (against ensemble collapse; not in the paper)",
    )

    @model_validator(mode="after")
    def _stochastic_for_localisation(self) -> Options:
        if self.localization != "none" and self.enkf_variant == "sqrt":
            raise ValueError("localization needs a stochastic ENKF variant (paper or exact-r)")
        return self


#: the aircraft's state dimension (Eq. 1); rows beyond it are augmented states (the wind)
_AIRCRAFT_NX = 12


def _diagonal_if_diagonal(Q):
    """``diag(Q) (nx,)`` when ``Q (nx, nx)`` is a concrete diagonal matrix, else ``Q`` itself.

    Process noise is then drawn as ``sqrt(q_i) N(0, 1)`` row by row instead of
    ``chol(Q) @ N(0, I)`` (an ``nx x nx`` matmul per member per step); the two agree to
    rounding (``cov_sqrt``'s jitter). A traced ``Q`` is returned unchanged.
    """
    if Q.ndim != 2:
        return Q
    try:
        Qn = np.asarray(Q)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return Q
    if np.any(Qn != np.diag(np.diag(Qn))):
        return Q
    return jnp.asarray(np.diag(Qn), Q.dtype)


def _gain_mask(localize: tuple[int, ...], model: MeasModel, nx: int, n_rows: int):
    """``(n_rows,)`` 0/1 gain mask: a linear sensor that measures none of ``localize`` may not
    update those states in any block; None when no mask applies (nonlinear sensors included).
    States beyond the aircraft's 12 (the horizontal wind of ``[filter] wind = "estimate"``,
    observable through positions and ground speeds only) are localised with them."""
    if localize and nx > _AIRCRAFT_NX:
        localize = tuple(localize) + tuple(range(_AIRCRAFT_NX, nx))
    if not localize or not model.linear or set(localize) & {int(j) for j in model.idx}:
        return None
    mk = np.ones(n_rows)
    for b in range(n_rows // nx):
        mk[[b * nx + i for i in localize]] = 0.0
    return mk


class EnKF(Estimator):
    """The ENKF (Eqs. 12-18, B1-B2) through the estimator interface: ``M`` members, analysis
    ``variant``, multiplicative ``inflation``, the state indices ``localize`` localised."""

    kind = "enkf"
    ensemble_step = True

    def __init__(self, M: int, variant: str, inflation: float, localize: tuple[int, ...]):
        self.members = int(M)
        self.variant = variant
        self.inflation = float(inflation)
        self.localize = tuple(int(i) for i in localize)

    def init(self, key, x0, P0, n_slots: int = 0) -> EnKFState:
        return init(key, x0, P0, self.members, n_slots)

    def predict(self, state, u, step_fn, Q, key=None) -> EnKFState:
        return forecast(state, u, step_fn, _diagonal_if_diagonal(jnp.asarray(Q)), key)

    def update(self, state, model, z, sigma, valid=True, slot=None, key=None, aux=None):
        mask = _gain_mask(self.localize, model, block_size(state), state.X.shape[0])
        out, inf = analysis(
            state,
            z,
            model.idx,
            None,
            valid,
            key,
            slot=slot,
            variant=self.variant,
            sigma=sigma,
            inflation=self.inflation,
            gain_mask=mask,
            h=model.h,
            aux=aux,
        )
        return out, UpdateInfo(inf.innovation, inf.nis, inf.K)

    def gain_check(self, state_before, model, sigma, slot, info, aux=None):
        """Appendix B: ``(||K_closed − K_ens||_F, ||K_closed||_F)`` for the update just made."""
        if model.linear:
            Kc = closed_form_gain(state_before, model.idx, sigma=sigma, slot=slot)
        else:
            nx = block_size(state_before)
            xm = jnp.mean(state_before.X, axis=1)
            xb = lax.dynamic_slice(
                xm, (jnp.asarray(linalg.block_start(nx, slot), jnp.int32),), (nx,)
            )
            Kc = closed_form_gain(
                state_before, H=model.jacobian(xb, aux)[1], sigma=sigma, slot=slot
            )
        return jnp.sqrt(jnp.sum((Kc - info.K) ** 2)), jnp.sqrt(jnp.sum(Kc**2))

    def clone(self, state, slot) -> EnKFState:
        return clone(state, slot)

    def release(self, state, slot) -> EnKFState:
        return release(state, slot)

    def mean_cov(self, state):
        return mean_cov(state)

    def mean_std(self, state):
        return mean_std(state)


def build(
    options: Options | None = None,
    *,
    particles: int | None = None,
    variant: str | None = None,
    inflation: float | None = None,
    localize: tuple[int, ...] | None = None,
) -> EnKF:
    """The ENKF as an :class:`~urbannav.filters.interface.Estimator`.

    Keyword arguments override ``options`` (``variant`` is ``enkf_variant``); ``localize`` is
    the tuple of state indices localised (``localization = "position"`` is ``(0, 1)``)."""
    o = options or Options()
    M = int(o.particles if particles is None else particles)
    var = o.enkf_variant if variant is None else variant
    infl = float(o.inflation if inflation is None else inflation)
    if localize is None:
        localize = (0, 1) if o.localization == "position" else ()
    localize = tuple(int(i) for i in localize)
    if var not in VARIANTS:
        raise InputError(
            f"ENKF variant must be one of {', '.join(VARIANTS)}", field="enkf_variant", value=var
        )
    if M < 2:
        raise InputError("the ENKF needs at least 2 particles", field="particles", value=M)
    if localize and var == "sqrt":
        raise InputError(
            "localisation needs a stochastic ENKF variant", field="enkf_variant", value=var
        )

    return EnKF(M, var, infl, localize)
