"""Shared pieces of the filter tests: linear-Gaussian models, an engine-like delay line, and a
closed-form Kalman filter in NumPy (independent of the code under test)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

DT = 0.1
# 2-D constant velocity with a slight coupling: x = [pN, pE, vN, vE].
A_CV = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0.02], [0, 0, -0.02, 1]], dtype=float)
B_CV = np.array([[0, 0], [0, 0], [DT, 0], [0, DT]], dtype=float)
Q_CV = np.diag([1e-4, 1e-4, 4e-3, 4e-3])


def linear_step(x, u):
    """``x_next = A x + B u`` (jax)."""
    return jnp.asarray(A_CV, x.dtype) @ x + jnp.asarray(B_CV, x.dtype) @ u


def simulate_linear(rng, x0, n_steps, us):
    """Truth ``(n_steps + 1, 4)`` with process noise ``N(0, Q_CV)`` per step (NumPy)."""
    L = np.linalg.cholesky(Q_CV)
    xs = [np.asarray(x0, float)]
    for k in range(n_steps):
        xs.append(A_CV @ xs[-1] + B_CV @ us[k] + L @ rng.standard_normal(4))
    return np.array(xs)


def acquisitions(n_steps, period, phase):
    """Steps ``1..n_steps`` at which a sensor acquires (the filter step k = 1.. handles x_k)."""
    return [k for k in range(1, n_steps + 1) if k >= phase and (k - phase) % period == 0]


def make_measurements(rng, xs, sensors, sigmas, n_steps):
    """``{name: {k_acq: z}}`` for each sensor (z = x[idx] + noise)."""
    out = {}
    for s, sig in zip(sensors, sigmas, strict=True):
        out[s.name] = {
            k: xs[k][list(s.idx)] + sig * rng.standard_normal(len(s.idx))
            for k in acquisitions(n_steps, s.period_steps, s.phase_steps)
        }
    return out


def arrival_arrays(meas, sensors, sigmas, n_steps, delays=None):
    """Engine-style delay line: per sensor ``(Z (n_steps, m), SIG (n_steps, m), VALID (n_steps,))``
    with row ``k - 1`` holding what ARRIVES at step ``k`` (acquired at ``k - delay``)."""
    arrs = []
    for i, s in enumerate(sensors):
        d = s.delay_steps if delays is None else delays[i]
        m = len(s.idx)
        Z = np.full((n_steps, m), np.nan)
        V = np.zeros(n_steps, bool)
        for ka, z in meas[s.name].items():
            ka_arr = ka + d
            if ka_arr <= n_steps:
                Z[ka_arr - 1] = z
                V[ka_arr - 1] = True
        SIG = np.broadcast_to(np.asarray(sigmas[i], float), (n_steps, m)).copy()
        arrs.append((jnp.asarray(Z), jnp.asarray(SIG), jnp.asarray(V)))
    return tuple(arrs)


def run_scan(filt, fstate, us, arrs, key):
    """``lax.scan`` of ``filt.step`` over ``k = 1..n``; returns final state and stacked info."""
    n = us.shape[0]

    def body(fs, inp):
        k, u, arr, kk = inp
        fs, info = filt.step(fs, u, k, arr, kk)
        return fs, (info, fs)

    ks = jnp.arange(1, n + 1, dtype=jnp.int32)
    keys = jax.random.split(key, n)
    return jax.lax.scan(body, fstate, (ks, us, arrs, keys))


def kf_reference(x0, P0, us, meas, sensors, sigmas, n_steps, cutoff=None):
    """Closed-form KF (NumPy): every measurement fused at its acquisition step, sensors in order.

    ``cutoff[name]``: fuse only acquisitions ``k_a <= cutoff[name]``. Returns lists of means and
    covariances after each step ``k = 1..n_steps`` (index k - 1).
    """
    x, P = np.asarray(x0, float).copy(), np.asarray(P0, float).copy()
    xs, Ps = [], []
    for k in range(1, n_steps + 1):
        x = A_CV @ x + B_CV @ us[k - 1]
        P = A_CV @ P @ A_CV.T + Q_CV
        for s, sig in zip(sensors, sigmas, strict=True):
            if k not in meas[s.name]:
                continue
            if cutoff is not None and k > cutoff.get(s.name, np.inf):
                continue
            H = np.zeros((len(s.idx), 4))
            H[np.arange(len(s.idx)), list(s.idx)] = 1
            R = np.diag(np.broadcast_to(np.asarray(sig, float), (len(s.idx),)) ** 2)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (meas[s.name][k] - H @ x)
            IKH = np.eye(4) - K @ H
            P = IKH @ P @ IKH.T + K @ R @ K.T
        xs.append(x.copy())
        Ps.append(P.copy())
    return xs, Ps
