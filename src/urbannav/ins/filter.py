"""The error-state (indirect) extended Kalman filter of the strapdown INS (issue 32).

The filter carries a *nominal* state (:class:`~urbannav.ins.error_state.InsState`: the
mechanised navigation state and the bias estimates) and the covariance ``P`` (15, 15) of the
error ``dx = [dp, dv, dtheta, db_a, db_g]`` about it (conventions of
:mod:`urbannav.ins.error_state`: ``p = p_hat + dp``, ``C_nb = exp([dtheta x]) C_hat_nb``,
``b = b_hat + db``). The error's mean is zero between updates: every update's estimate is
injected into the nominal state and the error reset (Groves 2013, 2nd ed., Sec. 14.1-14.2,
closed-loop error-state integration; Sola 2017, "Quaternion kinematics for the error-state
Kalman filter", Sec. 6 and 7; section numbers of Groves not checked against a copy).

Predict, over ``dt`` from ``t_k`` (the state's time) to ``t_{k+1}`` with the IMU samples at both
ends (the trapezoid step of :func:`urbannav.ins.mechanisation.step`; the state keeps the
previous sample)::

    f_hat_k   = f_meas_k - b_hat_a,k            w_hat_k   = w_meas_k - b_hat_g,k
    b_hat_{k+1} = exp(-dt / T) b_hat_k          (propagate_bias, the Gauss-Markov mean)
    f_hat_k+1 = f_meas_k+1 - b_hat_a,k+1        w_hat_k+1 = w_meas_k+1 - b_hat_g,k+1
    nav_{k+1} = step(nav_k, f_hat_k, w_hat_k, f_hat_k+1, w_hat_k+1, dt)
    F, G      = system_matrices(q_hat_k, f_hat_k, T_a, T_g)   (held over the step, at t_k)
    Phi, Qd   = discretise(F, G, Qc, dt, exact)               (Van Loan, or I + F dt, G Qc G^T dt)
    P_{k+1}   = Phi P_k Phi^T + Qd

Update with a measurement ``z = h(x) + v``, ``v ~ N(0, R)``, linearised about the nominal state
(``h(x) ~ h(x_hat) + H dx``, ``H`` (m, 15) the Jacobian with respect to the *error* state)::

    nu  = z - h(x_hat)                 innovation (m,)
    S   = H P H^T + R                  K = P H^T S^-1
    dx  = K nu                         (the prior error mean is zero)
    P+  = (I - K H) P (I - K H)^T + K R K^T             (Joseph form)
    nis = nu^T S^-1 nu
    (x_hat, P) <- inject_and_reset(x_hat, dx, P+)      (G_r P+ G_r^T, G_r = I + [dtheta/2 x] block)

masked by ``valid`` (a bool, traced or static): when False the state is returned unchanged and
the innovation and NIS are NaN (the convention of :mod:`urbannav.filters.interface`).

:func:`position_measurement` / :func:`velocity_measurement` give ``(h, H)`` of a GNSS position
fix in NED (optionally at a lever arm ``l_b`` from the IMU: ``p_ant = p + C_nb l_b``, so
``H = [I, 0, -[(C_hat l_b) x], 0, 0]``) and of a NED velocity fix (lever arm neglected:
``H = [0, I, 0, 0, 0]``).

Pure JAX, static shapes ((15,), (15, 15), (m,)); every function jit-, vmap- and scan-able. The
state is a NamedTuple so that a later ``Estimator`` subclass (:mod:`urbannav.filters.interface`)
can hold it with the IMU sample as the process input.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg

from urbannav.ins import error_state as es
from urbannav.ins import mechanisation as me
from urbannav.ins.imu_errors import ImuParams


class InsFilterState(NamedTuple):
    """The filter's state.

    ``nominal``: :class:`~urbannav.ins.error_state.InsState` at ``t_k``; ``P`` (15, 15): the
    error covariance; ``f_prev_b``, ``w_prev_b`` (3,): the raw IMU sample at ``t_k`` (m/s^2,
    rad/s) that the next trapezoid step starts from; ``primed`` (bool ()): whether that sample
    is set (when False the next :func:`predict` uses its own sample at both ends)."""

    nominal: es.InsState
    P: jax.Array
    f_prev_b: jax.Array
    w_prev_b: jax.Array
    primed: jax.Array


def init(nav0: me.NavState, b_a0, b_g0, P0, f_meas0_b=None, w_meas0_b=None) -> InsFilterState:
    """The filter at ``t_0``: nominal ``(nav0, b_a0 (3,), b_g0 (3,))``, covariance ``P0``
    (15, 15) and, if given, the IMU sample ``f_meas0_b``, ``w_meas0_b`` (3,) at ``t_0``
    (otherwise the first :func:`predict` starts from its own sample: a rectangle step)."""
    dtype = nav0.v_n.dtype
    primed = f_meas0_b is not None and w_meas0_b is not None
    z = jnp.zeros(3, dtype)
    return InsFilterState(
        es.InsState(nav0, jnp.asarray(b_a0, dtype), jnp.asarray(b_g0, dtype)),
        jnp.asarray(P0, dtype),
        z if f_meas0_b is None else jnp.asarray(f_meas0_b, dtype),
        z if w_meas0_b is None else jnp.asarray(w_meas0_b, dtype),
        jnp.asarray(primed),
    )


def predict(
    state: InsFilterState,
    f_meas_b,
    w_meas_b,
    params: ImuParams,
    dt_s,
    exact: bool = True,
    g_mps2=me.G_MPS2,
) -> InsFilterState:
    """Propagate from ``t_k`` to ``t_{k+1} = t_k + dt_s`` with the raw IMU sample ``f_meas_b``
    (3,) m/s^2, ``w_meas_b`` (3,) rad/s at ``t_{k+1}`` (module docstring): nominal by the
    bias-corrected trapezoid step and the Gauss-Markov bias mean, ``P <- Phi P Phi^T + Qd``
    with ``Qc`` = :func:`~urbannav.ins.error_state.noise_psd` of ``params``. ``exact`` (static)
    picks Van Loan's ``(Phi, Qd)`` or the first-order pair."""
    nom = state.nominal
    f_k = jnp.where(state.primed, state.f_prev_b, f_meas_b)
    w_k = jnp.where(state.primed, state.w_prev_b, w_meas_b)
    tau_a, tau_g = params.accel.gm_tau_s, params.gyro.gm_tau_s
    b_a1 = es.propagate_bias(nom.b_a, tau_a, dt_s)
    b_g1 = es.propagate_bias(nom.b_g, tau_g, dt_s)
    f_hat_k = f_k - nom.b_a
    nav1 = me.step(nom.nav, f_hat_k, w_k - nom.b_g, f_meas_b - b_a1, w_meas_b - b_g1, dt_s, g_mps2)
    F, G = es.system_matrices(nom.nav.q_nb, f_hat_k, tau_a, tau_g)
    phi, qd = es.discretise(F, G, es.noise_psd(params), dt_s, exact)
    P = propagate_covariance(state.P, phi, qd)
    return InsFilterState(
        es.InsState(nav1, b_a1, b_g1),
        0.5 * (P + P.T),
        jnp.asarray(f_meas_b, f_k.dtype),
        jnp.asarray(w_meas_b, w_k.dtype),
        jnp.asarray(True),
    )


def propagate_covariance(P, phi, qd):
    """``P <- Phi P Phi^T + Qd`` on the current 15-block of a covariance that may be augmented
    with clone blocks (``P`` (15 (1 + S), 15 (1 + S))): ``P_cc <- Phi P_cc Phi^T + Qd``,
    ``P_cs <- Phi P_cs``, the clones' own blocks held (stochastic cloning, Sec. III.E)."""
    n = es.N_ERROR
    P = P.at[:n, :].set(phi @ P[:n, :])
    P = P.at[:, :n].set(P[:, :n] @ phi.T)
    return P.at[:n, :n].add(qd)


def kalman_update(P, nu, H, R):
    """``(dx (n,), P+ (n, n), nis ())`` of the error-state update with innovation ``nu (m,)``,
    Jacobian ``H (m, n)`` and noise ``R (m, m)`` about a zero prior error: ``S = H P H^T + R``,
    ``K = P H^T S^-1`` (Cholesky), ``dx = K nu``, Joseph form ``P+ = (I - K H) P (I - K H)^T +
    K R K^T`` (symmetrised), ``nis = nu^T S^-1 nu``. ``n`` may include clone blocks."""
    S = H @ P @ H.T + R
    S = 0.5 * (S + S.T)
    cho = jax.scipy.linalg.cho_factor(S, lower=True)
    K = jax.scipy.linalg.cho_solve(cho, H @ P).T  # P H^T S^-1 (P, S symmetric)
    nis = nu @ jax.scipy.linalg.cho_solve(cho, nu)
    ikh = jnp.eye(P.shape[0], dtype=P.dtype) - K @ H
    P_plus = ikh @ P @ ikh.T + K @ R @ K.T
    return K @ nu, 0.5 * (P_plus + P_plus.T), nis


def sequential_update(P, nu, H, r_diag):
    """:func:`kalman_update` for a diagonal ``R = diag(r_diag)`` (m,) as ``m`` scalar updates
    (equal in exact arithmetic; ``O(m n^2)`` instead of ``O(n^3)``): row ``j`` with ``h_j``
    (n,), ``u = P h_j``, ``s = h_j^T u + r_j``, the innovation ``e = nu_j - h_j^T dx`` against
    the state so far, ``dx <- dx + u e / s`` and ``P <- P - u u^T / s`` (the scalar row's Joseph
    form ``(I - k h^T) P (I - k h^T)^T + r k k^T`` with ``k = u / s`` is this exactly, and the
    outer product keeps ``P`` symmetric); ``nis`` the sum of the rows' ``e^2 / s`` (the batch
    NIS, by the chain rule of sequential whitening). The rows are unrolled (``m`` is static)."""
    n = P.shape[0]
    dx = jnp.zeros((n,), P.dtype)
    nis = jnp.zeros((), P.dtype)
    for j in range(H.shape[0]):
        h = H[j]
        u = P @ h
        s = h @ u + r_diag[j]
        e = nu[j] - h @ dx
        dx = dx + u * (e / s)
        w = u * jax.lax.rsqrt(s)
        P = P - jnp.outer(w, w)  # w_i w_j: symmetric bit for bit
        nis = nis + e * e / s
    return dx, P, nis


def noise_cov(R_or_sigma, m: int, dtype):
    """``R (m, m)`` from a covariance or from standard deviations ``sigma (m,)``."""
    r = jnp.asarray(R_or_sigma, dtype)
    if r.ndim == 2:
        return r
    return jnp.diag(jnp.broadcast_to(r, (m,)) ** 2)


def update(state: InsFilterState, z, h_nominal, H, R, valid=True):
    """Fuse ``z`` (m,) with prediction ``h_nominal = h(x_hat)`` (m,), error-state Jacobian
    ``H`` (m, 15) and noise ``R`` (m, m), or its standard deviations ``sigma`` (m,) for
    ``R = diag(sigma^2)``: the Joseph-form update of the error state, then
    :func:`~urbannav.ins.error_state.inject_and_reset` (module docstring). Returns ``(state,
    innovation (m,), nis ())``; masked by ``valid`` (state unchanged, NaN innovation and NIS,
    when False)."""
    P = state.P
    dtype = P.dtype
    z = jnp.asarray(z, dtype)
    H = jnp.asarray(H, dtype)
    m = z.shape[0]
    Rm = noise_cov(R, m, dtype)
    nu = z - h_nominal
    dx, P_plus, nis = kalman_update(P, nu, H, Rm)
    nominal, _, P_reset = es.inject_and_reset(state.nominal, dx, P_plus)
    new = state._replace(nominal=nominal, P=0.5 * (P_reset + P_reset.T))
    valid = jnp.asarray(valid)
    out = jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, state)
    nan = jnp.asarray(jnp.nan, dtype)
    return out, jnp.where(valid, nu, nan), jnp.where(valid, nis, nan)


def position_measurement(state: InsFilterState, lever_arm_b=None):
    """``(h (3,), H (3, 15))`` of a position fix in NED (m) of an antenna at ``lever_arm_b``
    (3,) m body axes from the IMU (None: at the IMU): ``h = p_hat + C_hat l``,
    ``H = [I, 0, -[(C_hat l) x], 0, 0]`` (``C = exp([dtheta x]) C_hat`` to first order)."""
    nav = state.nominal.nav
    dtype = nav.p_n.dtype
    H = jnp.zeros((3, es.N_ERROR), dtype).at[:, es.DP].set(jnp.eye(3, dtype=dtype))
    if lever_arm_b is None:
        return nav.p_n, H
    l_n = me.quat_to_dcm(nav.q_nb) @ jnp.asarray(lever_arm_b, dtype)
    return nav.p_n + l_n, H.at[:, es.DTH].set(-es.skew(l_n))


def velocity_measurement(state: InsFilterState):
    """``(h (3,), H (3, 15))`` of a velocity fix in NED (m/s) at the IMU: ``h = v_hat``,
    ``H = [0, I, 0, 0, 0]`` (a lever arm's ``omega x l`` term is not modelled)."""
    nav = state.nominal.nav
    dtype = nav.v_n.dtype
    H = jnp.zeros((3, es.N_ERROR), dtype).at[:, es.DV].set(jnp.eye(3, dtype=dtype))
    return nav.v_n, H
