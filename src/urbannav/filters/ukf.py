"""Unscented Kalman filter with clone slots for delayed measurements (scaled unscented transform).

Not in the paper (its filters are the EKF and the ENKF, Sec. III.E); the third estimator behind
the interface of :mod:`urbannav.filters.interface`. References: Julier & Uhlmann 1997; Julier
2002 ("The scaled unscented transformation"); Wan & van der Merwe 2000; the statistical linear
regression view: Lefebvre, Bruyninckx & De Schutter 2002, Särkkä 2013 (Ch. 5).

State layout (as the EKF's): ``x (n,)``, ``P (n, n)``, ``n = nx (1 + n_slots)``; rows ``0:nx``
the current block ``c``, rows ``nx(1+s) : nx(2+s)`` clone slot ``s``; ``occupied (n_slots,)``.

Scaled unscented transform of a block ``b`` (mean ``x_b (nx,)``, covariance ``P_bb``)::

    λ = α² (nx + κ) − nx,      γ = sqrt(nx + λ) = α sqrt(nx + κ)
    L = chol(P_bb)                     (:func:`chol`: jitter nx eps(dtype) of each variance)
    X_0 = x_b,  X_i = x_b + γ L_i,  X_{nx+i} = x_b − γ L_i      (i = 1..nx; 2 nx + 1 points)
    Wm_0 = λ/(nx+λ),  Wc_0 = Wm_0 + 1 − α² + β,  Wm_i = Wc_i = w = 1/(2 (nx+λ)) = 1/(2γ²)

Conditioning. The textbook sums ``Σ Wm_j Y_j`` and ``Σ Wc_j (Y_j − ȳ)(Y_j − ȳ)ᵀ`` with the
default α = 1e-3 weigh ``Y_0`` by ``Wm_0 ≈ −1e6`` and cancel to six digits. They are evaluated
here, exactly equal in exact arithmetic, from the deviations from the central point
``a_i = f(X_i) − f(X_0)``, ``b_i = f(X_{nx+i}) − f(X_0)`` (rows of ``a, b (nx, m)``)::

    ȳ    = f(X_0) + μ,           μ = w Σ_i (a_i + b_i)                       (Σ Wm = 1)
    P_yy = w Σ_i (a_i a_iᵀ + b_i b_iᵀ) + (β − α²) μ μᵀ                       (Σ Wc = 2 − α² + β)
    P_by = Σ Wc_j (X_j − x_b)(Y_j − ȳ)ᵀ = L Δᵀ / (2γ),  Δ = (a − b)ᵀ (m, nx)  (Σ Wc_j (X_j − x_b) = 0)

with ``Y (2 nx + 1, m)`` the images of the points, ``ȳ (m,)``, ``P_yy (m, m)``, ``P_by (nx, m)``.

``P_yy`` is a Gram matrix plus ``(β − α²) μ μᵀ``; splitting ``a aᵀ + b bᵀ = ½ ((a−b)(a−b)ᵀ +
(a+b)(a+b)ᵀ)`` shows it is PSD for every ``f`` iff ``β nx + α² κ ≥ 0`` (always for κ ≥ 0), and
that ``P_yy ≥ P_yb P_bb⁻¹ P_by``; :class:`Options` refuses the other combinations.

Statistical linear regression. The UT's linearisation of ``f`` about block ``b`` is
``A = P_yb P_bb⁻¹ = Δ L⁻¹ / (2γ) (m, nx)`` (with ``P_bb = L Lᵀ``; ``A = F`` exactly for linear
``f``). Every other block ``s`` enters only through it: ``x_s = P_sb P_bb⁻¹ x_b + e`` with ``e``
independent of ``x_b`` (exact for a Gaussian prior), so ``P_ys = A P_bs = Δ (L⁻¹ P_bs) / (2γ)``
(one triangular solve; bounded even where ``L`` is nearly singular, because ``P_bs`` is then
small in the same directions).

Predict (sigma points of the current block only: 2 nx + 1 calls of ``step_fn``, vmapped)::

    x⁻_c = ȳ,  P⁻_cc = P_yy + Q,  P⁻_cs = A P_cs  (clones held: x⁻_s = x_s, P⁻_ss = P_ss)

``P⁻`` is PSD by construction: ``P_yy ≥ A P_cc Aᵀ ≥ A P_cs P_ss⁻¹ P_sc Aᵀ``. ``step_fn`` is
called on all points at once, so :func:`build` sets ``ensemble_step`` (the engine then hands it
the unrolled RK4; measured on the aircraft, float32, 25 points, CPU: 34 us per predict against
39 us with the looped RK4, 20 against 25 us per run under a vmap over 64 runs; compile ~2x
longer).

Update with ``z = h(x_b) + v``, ``v ~ N(0, R)``, ``b`` the current block or a clone (sigma
points of block ``b`` only; ``h`` through :meth:`MeasModel.predict`)::

    ẑ = ȳ,  S = P_yy + R,  P_xz = P_{x b} P_bb⁻¹ P_bz = (L⁻¹ P_{b x})ᵀ Δᵀ / (2γ)   (n, m)
    K = P_xz S⁻¹,  ν = z − ẑ,  x ← x + K ν,  NIS = νᵀ S⁻¹ ν
    P ← P − K P_xzᵀ − P_xz Kᵀ + K S Kᵀ                               (then symmetrised)

The covariance update is the expanded Joseph form of the EKF (:mod:`urbannav.filters.ekf`):
with ``H = A`` and ``R' = R + (P_yy − A P_bb Aᵀ)`` (the PSD nonlinearity residual) it is
``(I − K H_a) P (I − K H_a)ᵀ + K R' Kᵀ``, equal to ``P − K S Kᵀ`` for the optimal gain. A linear
selection (``model.idx``) takes the exact closed-form path (``P_xz = P[:, b][:, idx]``, no sigma
points). Masked by ``valid`` as the EKF: state unchanged and NaN innovation, NIS and gain when
False; a NaN ``z`` or ``sigma`` or an empty slot (``P_bb = 0``) is replaced before use.

Precision. The UT reads ``f`` at distances ``γ L_i`` from ``x_b``: it is a finite-difference
scheme with step ``γ`` standard deviations, and no rearrangement removes the rounding of ``f``
itself (``≈ 6e-8 |f|`` in float32), which the mean correction ``μ`` amplifies by ``w = 1/(2γ²)``
(4e4 for α = 1e-3, nx = 12) and ``A`` by ``1/(2γ)``. Measured on the aircraft (trim at 30 m/s,
1.5 km from the origin, Table 8's P0, 500 predicts of 0.01 s), float32 against float64: α = 1e-3
puts the mean 1.9 standard deviations off and the covariance is meaningless; α = 0.1: 3e-3 sd,
α = 1: 3e-4 sd (the EKF: 2e-3 sd). A float32 range-beacon filter with α = 1e-3 diverges. The
default is therefore α = 1 (points ``sqrt(12) = 3.5`` sd out; with β = 2, κ = 0: λ = 0,
``Wm_0 = 0``, ``Wc_0 = 2``), which runs in the engine's float32 default: in the paper's test 3
(16 runs, 20 s) it gives final RMS x_N / x_E 0.72 / 1.52 m against the EKF's 0.70 / 1.52 m.
Wan & van der Merwe's α = 1e-3 remains an option for float64 studies
(``montecarlo.precision = "float64"``).
:func:`chol` scales its jitter by each variance (a jitter relative to the trace, as
``linalg.cov_sqrt``'s, acts as process noise ``1e-7 tr(P) / nx`` per step on every state in
float32, which swamped the angles' variances next to positions').
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from urbannav.errors import InputError
from urbannav.filters import linalg
from urbannav.filters.gaussian import GaussianEstimator, GaussianState, block_size
from urbannav.filters.interface import UpdateInfo
from urbannav.measurement import MeasModel

#: state dimension the Options are checked against (the aircraft, Eq. 1)
AIRCRAFT_NX = 12


#: the UKF's state is the shared Gaussian one (:mod:`urbannav.filters.gaussian`)
UKFState = GaussianState


# ----------------------------------------------------------------------------- parameters
def _check_params(nx: int, alpha: float, beta: float, kappa: float) -> tuple[str, str] | None:
    """``(option, why)`` when ``(alpha, beta, kappa)`` is unusable for blocks of size ``nx``."""
    if not 0 < alpha <= 1:
        return "ukf_alpha", "must be in (0, 1]"
    if not beta >= 0:
        return "ukf_beta", "must be >= 0"
    if not nx + kappa > 0:
        return (
            "ukf_kappa",
            f"nx + kappa must be > 0 (nx + lambda = alpha^2 (nx + kappa); nx = {nx})",
        )
    if not beta * nx + alpha**2 * kappa >= 0:
        return "ukf_kappa", (
            f"beta nx + alpha^2 kappa must be >= 0 (nx = {nx}), else the sigma-point covariance "
            "is not PSD"
        )
    return None


class UTParams(NamedTuple):
    """Static constants of the scaled UT for block size ``nx``: ``gamma = sqrt(nx + λ)``,
    ``w = 1/(2 (nx + λ))`` (the weight of every point but the central one) and
    ``beta_m_alpha2 = β − α²``."""

    nx: int
    gamma: float
    w: float
    beta_m_alpha2: float


def ut_params(nx: int, alpha: float, beta: float, kappa: float) -> UTParams:
    """:class:`UTParams` for block size ``nx`` (InputError naming the option when unusable)."""
    bad = _check_params(nx, alpha, beta, kappa)
    if bad is not None:
        value = {"ukf_alpha": alpha, "ukf_beta": beta, "ukf_kappa": kappa}[bad[0]]
        raise InputError(bad[1], field=bad[0], value=value)
    g2 = alpha**2 * (nx + kappa)  # nx + lambda
    return UTParams(nx, g2**0.5, 0.5 / g2, beta - alpha**2)


def weights(nx: int, alpha: float, beta: float, kappa: float):
    """Textbook weights ``(Wm (2nx+1,), Wc (2nx+1,), gamma)`` (for reference and tests)."""
    g2 = alpha**2 * (nx + kappa)  # nx + lambda, without the cancellation of lambda + nx
    Wm = jnp.full((2 * nx + 1,), 0.5 / g2).at[0].set(1.0 - nx / g2)
    Wc = Wm.at[0].add(1.0 - alpha**2 + beta)
    return Wm, Wc, g2**0.5


def chol(P):
    """Lower ``L (k, k)`` with ``L Lᵀ = P + ε diag(P)``, ``ε = k · eps(dtype)``, for PSD ``P``.

    The jitter is relative to each state's own variance (Cholesky of the correlation matrix
    plus ``ε I``, scaled back), so badly scaled states (positions in m², angles in rad²) do not
    receive a variance of order ``ε tr(P) / k`` each step as with a trace-relative jitter; a
    zero row stays (nearly) zero.
    """
    P = linalg.symmetrise(P)
    k = P.shape[-1]
    fi = jnp.finfo(P.dtype)
    s = jnp.sqrt(jnp.maximum(jnp.diagonal(P), fi.tiny))
    C = P / (s[:, None] * s[None, :])
    Lc = jnp.linalg.cholesky(C + (k * fi.eps) * jnp.eye(k, dtype=P.dtype))
    return s[:, None] * Lc


def sigma_points(xb, Pb, p: UTParams):
    """``(X (2 nx + 1, nx), L (nx, nx))``: ``x_b``, ``x_b + γ L_i``, ``x_b − γ L_i``."""
    L = chol(Pb)
    D = p.gamma * L.T  # rows gamma L_i
    return jnp.concatenate([xb[None], xb[None] + D, xb[None] - D], axis=0), L


def moments(Y, p: UTParams):
    """UT moments from the images ``Y (2 nx + 1, m)`` of the sigma points, centred on ``Y_0``.

    Returns ``(ȳ (m,), P_yy (m, m), Δ (m, nx))`` with ``Δ_i = Y_i − Y_{nx+i}`` (so that
    ``P_by = L Δᵀ / (2γ)`` and the regression matrix is ``A = Δ L⁻¹ / (2γ)``).
    """
    nx = p.nx
    y0 = Y[0]
    a = Y[1 : nx + 1] - y0
    b = Y[nx + 1 :] - y0
    mu = p.w * jnp.sum(a + b, axis=0)
    Pyy = p.w * (a.T @ a + b.T @ b) + p.beta_m_alpha2 * jnp.outer(mu, mu)
    return y0 + mu, linalg.symmetrise(Pyy), (a - b).T


def unscented_transform(fn: Callable, xb, Pb, alpha=1e-3, beta=2.0, kappa=0.0):
    """``(ȳ (m,), P_yy (m, m), P_xy (nx, m))`` of ``y = fn(x)``, ``x ~ N(xb (nx,), Pb)``."""
    p = ut_params(xb.shape[0], alpha, beta, kappa)
    X, L = sigma_points(xb, Pb, p)
    ybar, Pyy, Dl = moments(jax.vmap(fn)(X).astype(xb.dtype), p)
    return ybar, Pyy, L @ Dl.T / (2.0 * p.gamma)


# ----------------------------------------------------------------------------- the filter
def _tri(L, B):
    """``L⁻¹ B`` for lower-triangular ``L (k, k)`` and ``B (k, r)``."""
    return lax.linalg.triangular_solve(L, B, left_side=True, lower=True)


def predict(state: UKFState, u, step_fn: Callable, Q, p: UTParams) -> UKFState:
    """UT prediction of the current block through ``step_fn(x (nx,), u) -> (nx,)`` (see module
    doc); ``Q (nx, nx)`` or its diagonal ``(nx,)`` added to the current block
    (:func:`linalg.process_noise_cov`); clones held, their cross-covariance with the current
    block mapped by the regression matrix ``A``."""
    x, P = state.x, state.P
    dtype = x.dtype
    nx, n = block_size(state), x.shape[0]
    X, L = sigma_points(x[:nx], P[:nx, :nx], p)
    Y = jax.vmap(step_fn, in_axes=(0, None))(X, u).astype(dtype)
    ybar, Pyy, Dl = moments(Y, p)
    Q = linalg.process_noise_cov(Q, nx, dtype)
    P = P.at[:nx, :nx].set(Pyy + linalg.symmetrise(Q))
    if n > nx:
        C = Dl @ _tri(L, state.P[:nx, nx:]) / (2.0 * p.gamma)  # A P_cs (nx, n - nx)
        P = P.at[:nx, nx:].set(C).at[nx:, :nx].set(C.T)
    return state._replace(x=x.at[:nx].set(ybar), P=P)


def _kalman(state: UKFState, nu, Pxz, S, valid) -> tuple[UKFState, UpdateInfo]:
    """``K = P_xz S⁻¹``, mean and expanded-Joseph covariance update, masked by ``valid``."""
    x, P = state.x, state.P
    K = linalg.chol_solve_right(Pxz, S)
    P_new = linalg.symmetrise(P - K @ Pxz.T - Pxz @ K.T + (K @ S) @ K.T)
    x_new = x + K @ nu
    nis = linalg.quad_inv(nu, S)
    nan = jnp.asarray(jnp.nan, x.dtype)
    out = state._replace(x=jnp.where(valid, x_new, x), P=jnp.where(valid, P_new, P))
    return out, UpdateInfo(
        jnp.where(valid, nu, nan), jnp.where(valid, nis, nan), jnp.where(valid, K, nan)
    )


def update(
    state: UKFState, model: MeasModel, z, sigma, valid=True, slot=None, aux=None, *, p: UTParams
) -> tuple[UKFState, UpdateInfo]:
    """Fuse ``z (m,)`` with noise ``sigma (m,)`` (or ``R (m, m)``) measured on block ``slot``
    (None: current; int, static or traced: clone slot) through ``model`` (see module doc).
    Returns ``(state, UpdateInfo(innovation (m,), nis (), K (n, m)))``."""
    x, P = state.x, state.P
    dtype = x.dtype
    nx, n = block_size(state), x.shape[0]
    valid = jnp.asarray(valid, bool)
    Rm = linalg.noise_cov(jnp.asarray(sigma, dtype))
    m = Rm.shape[0]
    Rm = jnp.where(valid, Rm, jnp.eye(m, dtype=dtype))
    s0 = jnp.asarray(linalg.block_start(nx, slot), jnp.int32)
    zero = jnp.int32(0)
    xb = lax.dynamic_slice(x, (s0,), (nx,))
    Pxb = lax.dynamic_slice(P, (zero, s0), (n, nx))  # P[:, b]
    if model.linear:
        idx = jnp.asarray(tuple(int(i) for i in model.idx))
        zhat = xb[idx]
        Pxz = Pxb[:, idx]
        Pzz = lax.dynamic_slice(Pxz, (s0, zero), (nx, m))[idx]
    else:
        Pbb = lax.dynamic_slice(Pxb, (s0, zero), (nx, nx))
        # an invalid measurement may refer to an empty slot (P_bb = 0): factorise I instead
        Pbb = jnp.where(valid, Pbb, jnp.eye(nx, dtype=dtype))
        X, L = sigma_points(xb, Pbb, p)
        Z = jax.vmap(lambda xx: model.predict(xx, aux))(X).astype(dtype)
        zhat, Pzz, Dl = moments(Z, p)
        Pxz = _tri(L, Pxb.T).T @ Dl.T / (2.0 * p.gamma)  # P_xb P_bb^-1 P_bz  (n, m)
    z = jnp.where(valid, jnp.asarray(z, dtype), zhat)
    S = linalg.symmetrise(Pzz + Rm)
    return _kalman(state, z - zhat, Pxz, S, valid)


# ----------------------------------------------------------------------------- the interface
class Options(BaseModel):
    """``[filter]`` keys of the UKF (scaled unscented transform, Wan & van der Merwe 2000)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    ukf_alpha: float = Field(
        1.0,
        gt=0,
        le=1,
        allow_inf_nan=False,
        description="UKF sigma-point spread alpha in (0, 1]: points at alpha sqrt(nx + kappa) "
        "standard deviations (default 1: float32-safe; Wan & van der Merwe's 1e-3 needs float64)",
    )
    ukf_beta: float = Field(
        2.0,
        ge=0,
        allow_inf_nan=False,
        description="UKF prior-distribution parameter beta >= 0 (2 is optimal for a Gaussian)",
    )
    ukf_kappa: float = Field(
        0.0,
        allow_inf_nan=False,
        description="UKF secondary scaling kappa; needs nx + kappa > 0 and "
        "beta nx + alpha^2 kappa >= 0 (PSD sigma-point covariance), nx = 12",
    )

    @field_validator("ukf_kappa")
    @classmethod
    def _usable(cls, kappa: float, info: ValidationInfo) -> float:
        alpha, beta = info.data.get("ukf_alpha"), info.data.get("ukf_beta")
        if alpha is not None and beta is not None:
            bad = _check_params(AIRCRAFT_NX, alpha, beta, kappa)
            if bad is not None:
                raise ValueError(bad[1])
        return kappa


class UKF(GaussianEstimator):
    """The UKF (scaled unscented transform) through the estimator interface."""

    kind = "ukf"
    ensemble_step = True  # the sigma points go through the process model at once

    def __init__(self, alpha: float, beta: float, kappa: float, *, draw_initial: bool = True):
        super().__init__(draw_initial=draw_initial)
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)

    def params(self, state) -> UTParams:
        return ut_params(block_size(state), self.alpha, self.beta, self.kappa)

    def predict(self, state, u, step_fn, Q, key=None):
        return predict(state, u, step_fn, Q, self.params(state))

    def update(self, state, model, z, sigma, valid=True, slot=None, key=None, aux=None):
        return update(state, model, z, sigma, valid, slot, aux, p=self.params(state))


def build(
    options: Options | None = None,
    *,
    alpha: float | None = None,
    beta: float | None = None,
    kappa: float | None = None,
    draw_initial: bool = True,
) -> UKF:
    """The UKF as an :class:`~urbannav.filters.interface.Estimator`.

    ``alpha``, ``beta``, ``kappa`` override ``ukf_alpha``, ``ukf_beta``, ``ukf_kappa``
    (InputError naming the option when out of range). ``draw_initial``: draw the initial
    estimate from ``N(x0, P0)`` as the paper does (Sec. III.E); False starts at ``x0``."""
    o = options or Options()
    over = {"ukf_alpha": alpha, "ukf_beta": beta, "ukf_kappa": kappa}
    over = {k: v for k, v in over.items() if v is not None}
    if over:
        try:
            o = Options(**{**o.model_dump(), **over})
        except ValidationError as err:
            e = err.errors()[0]
            loc = ".".join(str(q) for q in e.get("loc", ()))
            raise InputError(e.get("msg", "invalid"), field=loc, value=e.get("input")) from None
    a, b, k = o.ukf_alpha, o.ukf_beta, o.ukf_kappa

    return UKF(a, b, k, draw_initial=draw_initial)
