"""Linearisation at trim and the continuous LQR of the paper (Sec. III.C, Appendix C, Table C1).

``A = df/dx`` (12, 12) and ``B = df/du`` (12, 4) by ``jax.jacfwd`` (float64). The LQR acts on
the 11 feedback states ``FEEDBACK_STATES`` (Table C1 column order; x_N dropped: no state
depends on it, so the reduced system is exact). Reading of Burl's weighting with the scalar
``rho_bar`` (Appendix C): minimise

    J = integral( z^T z + rho_bar * v^T v ) dt,   z = D_x^{-1} dx_fb,   v = D_u^{-1} du,

i.e. ``Q = D_x^{-2}``, ``R = rho_bar D_u^{-2}``. By default ``D_x = I`` (z is the feedback
state error in SI units: m, m/s, rad, rad/s) and ``D_u = I`` (u in rad and N). The project's
design (:func:`design`, used by the guidance and the CLI) takes ``D_u = diag(1, 1, 1,
F_T,max)``: surfaces in radians, thrust as a fraction of its maximum (a throttle setting);
with it the h, q, beta, x_E, psi gains come out close to Table C1 in magnitude (see
``docs/paper-notes.md``). ``K = R^{-1} B^T P`` from ``scipy.linalg.solve_continuous_are``; the
control law is ``u = K (x_cmd - x) + u_trim`` (Eq. 3), closed loop ``A - B K``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from urbannav.errors import InputError
from urbannav.states import FEEDBACK_INDEX, N_INPUTS, N_STATES
from urbannav.vehicle.dynamics import derivatives
from urbannav.vehicle.params import AircraftParams

_jac_x = jax.jit(jax.jacfwd(derivatives, argnums=0))
_jac_u = jax.jit(jax.jacfwd(derivatives, argnums=1))


def linearise(params: AircraftParams, x, u) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``A = df/dx`` (12, 12) and ``B = df/du`` (12, 4) at ``(x, u)``, float64."""
    with jax.enable_x64(True):
        p64 = jax.tree.map(float, params)
        x64 = jnp.asarray(np.asarray(x, dtype=np.float64))
        u64 = jnp.asarray(np.asarray(u, dtype=np.float64))
        A = np.asarray(_jac_x(x64, u64, p64), dtype=np.float64)
        B = np.asarray(_jac_u(x64, u64, p64), dtype=np.float64)
    return A, B


def reduce(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 11-state feedback system: rows/columns ``FEEDBACK_INDEX`` of A, rows of B."""
    idx = np.asarray(FEEDBACK_INDEX)
    return np.asarray(A)[np.ix_(idx, idx)], np.asarray(B)[idx, :]


def lqr_weights(
    rho_bar: float = 10.0, state_scale=None, input_scale=None
) -> tuple[np.ndarray, np.ndarray]:
    """``Q = diag(state_scale)^-2`` (11, 11) and ``R = rho_bar diag(input_scale)^-2`` (4, 4)."""
    if not np.isfinite(rho_bar) or rho_bar <= 0.0:
        raise InputError("rho_bar must be positive", field="guidance.rho_bar", value=rho_bar)
    ds = np.ones(len(FEEDBACK_INDEX)) if state_scale is None else np.asarray(state_scale, float)
    du = np.ones(N_INPUTS) if input_scale is None else np.asarray(input_scale, float)
    if ds.shape != (len(FEEDBACK_INDEX),) or du.shape != (N_INPUTS,):
        raise ValueError("state_scale must be (11,) and input_scale (4,)")
    if np.any(ds <= 0) or np.any(du <= 0):
        raise InputError("LQR scales must be positive", field="guidance.lqr")
    return np.diag(ds**-2.0), rho_bar * np.diag(du**-2.0)


def lqr_gain(
    A: np.ndarray, B: np.ndarray, rho_bar: float = 10.0, *, state_scale=None, input_scale=None
) -> np.ndarray:
    """Continuous LQR gain ``K`` (4, 11) on the feedback states (Table C1 layout).

    ``A`` (12, 12) and ``B`` (12, 4) are reduced with :func:`reduce` (an (11, 11) / (11, 4)
    pair is used as given). ``K = R^-1 B^T P`` with ``A^T P + P A - P B R^-1 B^T P + Q = 0``.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.shape == (N_STATES, N_STATES):
        A, B = reduce(A, B)
    Q, R = lqr_weights(rho_bar, state_scale, input_scale)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def full_gain(K11: np.ndarray) -> np.ndarray:
    """Gain (4, 12) in STATE order from the (4, 11) feedback gain, with a zero x_N column."""
    K11 = np.asarray(K11)
    K = np.zeros(K11.shape[:-1] + (N_STATES,), dtype=K11.dtype)
    K[..., list(FEEDBACK_INDEX)] = K11
    return K


def closed_loop_eigenvalues(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Eigenvalues (11,) of ``A_fb - B_fb K_fb`` on the feedback states, sorted by real part.

    Accepts the full (12, 12)/(12, 4) pair with K (4, 12) or (4, 11), or the reduced pair."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if A.shape == (N_STATES, N_STATES):
        A, B = reduce(A, B)
    if K.shape == (N_INPUTS, N_STATES):
        K = K[:, list(FEEDBACK_INDEX)]
    ev = np.linalg.eigvals(A - B @ K)
    return ev[np.lexsort((ev.imag, ev.real))]


def design_input_scale(params: AircraftParams) -> np.ndarray:
    """The project's input normalisation ``D_u`` (4,): ``[1, 1, 1, thrust_max_n]``."""
    return np.array([1.0, 1.0, 1.0, float(params.thrust_max_n)])


def design(params: AircraftParams, x, u, rho_bar: float = 10.0):
    """LQR design at ``(x, u)``: returns ``(K11 (4, 11), A (12, 12), B (12, 4))`` with
    ``Q = I_11``, ``R = rho_bar diag(design_input_scale(params))^-2``."""
    A, B = linearise(params, x, u)
    K = lqr_gain(A, B, rho_bar, input_scale=design_input_scale(params))
    return K, A, B
