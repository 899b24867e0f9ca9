"""ENKF (Eqs. 12-18, B1-B2) against the closed-form Kalman filter on a linear-Gaussian system."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filters_testkit import A_CV, B_CV, Q_CV, linear_step

from urbannav.filters import enkf

H = np.array([[1.0, 0, 0, 0], [0, 0, 0.5, 0.5]])
SIG = np.array([0.6, 0.3])
X0 = np.array([0.0, 0.0, 1.0, 0.5])
P0 = np.diag([1.0, 1.0, 0.3, 0.3])
STEPS = 12


def _data():
    rng = np.random.default_rng(11)
    us = 0.3 * rng.standard_normal((STEPS, 2))
    zs = rng.standard_normal((STEPS, 2)) * SIG + np.array([0.5, 1.0])
    x, P = X0.copy(), P0.copy()
    for k in range(STEPS):
        x = A_CV @ x + B_CV @ us[k]
        P = A_CV @ P @ A_CV.T + Q_CV
        S = H @ P @ H.T + np.diag(SIG**2)
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (zs[k] - H @ x)
        P = (np.eye(4) - K @ H) @ P
    return us, zs, x, P


def _enkf_final(key, M, variant, us, zs):
    k0, k1 = jax.random.split(key)
    st = enkf.init(k0, jnp.asarray(X0), jnp.asarray(P0), M)

    def body(st, inp):
        u, z, kk = inp
        ka, kb = jax.random.split(kk)
        st = enkf.forecast(st, u, linear_step, jnp.asarray(Q_CV), ka)
        st, _ = enkf.analysis(st, z, jnp.asarray(H), jnp.asarray(SIG), True, kb, variant=variant)
        return st, None

    st, _ = jax.lax.scan(body, st, (jnp.asarray(us), jnp.asarray(zs), jax.random.split(k1, STEPS)))
    return enkf.mean_cov(st)


@pytest.mark.parametrize("variant", ["paper", "exact-r"])
def test_enkf_converges_to_kf_as_one_over_sqrt_n(variant):
    us, zs, xr, Pr = _data()
    seeds = 16
    Ns = (200, 800, 3200)
    err_m, err_P = [], []
    for M in Ns:
        f = jax.jit(jax.vmap(lambda k, M=M: _enkf_final(k, M, variant, us, zs)))
        xm, P = f(jax.random.split(jax.random.key(M), seeds))
        sd = np.sqrt(np.diag(Pr))
        err_m.append(np.sqrt(np.mean(((np.asarray(xm) - xr) / sd) ** 2)))
        err_P.append(
            np.sqrt(np.mean(np.sum((np.asarray(P) - Pr) ** 2, axis=(1, 2)))) / np.linalg.norm(Pr)
        )
    err_m, err_P = np.array(err_m), np.array(err_P)
    # Each 4x in N halves the RMS error (1/sqrt(N)); allow Monte Carlo slack over 16 seeds.
    slope_m = np.polyfit(np.log(Ns), np.log(err_m), 1)[0]
    slope_P = np.polyfit(np.log(Ns), np.log(err_P), 1)[0]
    assert -0.75 < slope_m < -0.3, (slope_m, err_m)
    assert -0.75 < slope_P < -0.3, (slope_P, err_P)
    # mean error ~ c / sqrt(N) with c ~ 2-5 std (analysis noise accumulated over 12 steps)
    assert err_m[-1] < 8 / np.sqrt(Ns[-1]) and err_P[-1] < 0.1, (err_m, err_P)


def test_init_and_forecast_moments():
    M = 20000
    st = enkf.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0), M, n_slots=1)
    assert st.X.shape == (8, M)
    xm, P = enkf.mean_cov(st)
    np.testing.assert_allclose(xm, X0, atol=5 * np.sqrt(P0.max() / M))
    np.testing.assert_allclose(P, P0, atol=5 * np.sqrt(2 / M))
    st = enkf.clone(st, 0)
    u = jnp.array([0.3, -0.2])
    st2 = enkf.forecast(st, u, linear_step, jnp.asarray(Q_CV), jax.random.key(1))
    xm2, P2 = enkf.mean_cov(st2)
    np.testing.assert_allclose(
        xm2, A_CV @ np.asarray(xm) + B_CV @ np.asarray(u), atol=5 * np.sqrt(1.0 / M)
    )
    np.testing.assert_allclose(P2, A_CV @ np.asarray(P) @ A_CV.T + Q_CV, atol=5 * np.sqrt(2 / M))
    np.testing.assert_array_equal(st2.X[4:], st.X[4:])  # clones held
    # diagonal Q form gives the same distribution; same key -> identical draws
    st3 = enkf.forecast(st, u, linear_step, jnp.asarray(np.diag(Q_CV)), jax.random.key(1))
    np.testing.assert_allclose(enkf.mean_cov(st3)[1], P2, atol=5 * np.sqrt(2 / M))


def test_exact_r_gain_is_closed_form_with_sample_covariance_and_paper_gain_converges():
    st = enkf.init(jax.random.key(3), jnp.asarray(X0), jnp.asarray(P0), 500, n_slots=1)
    st = enkf.clone(st, 0)
    st = enkf.forecast(st, jnp.zeros(2), linear_step, jnp.asarray(Q_CV), jax.random.key(4))
    Kc = enkf.closed_form_gain(st, jnp.asarray(H), jnp.asarray(SIG), slot=0)
    Ke = enkf.gain(
        st, jnp.asarray(H), jnp.asarray(SIG), jax.random.key(5), slot=0, variant="exact-r"
    )
    np.testing.assert_allclose(Ke, Kc, atol=1e-10)
    assert Kc.shape == (8, 2)
    # Appendix B: ||K_closed - K_paper||_F shrinks like 1/sqrt(N) (median over seeds).
    errs = []
    for M in (250, 4000):
        e = []
        for s in range(8):
            sm = enkf.init(jax.random.key(100 + s), jnp.asarray(X0), jnp.asarray(P0), M)
            K_true = P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + np.diag(SIG**2))
            Kp = enkf.gain(sm, jnp.asarray(H), jnp.asarray(SIG), jax.random.key(s), variant="paper")
            e.append(np.linalg.norm(np.asarray(Kp) - K_true))
        errs.append(np.median(e))
    assert errs[1] < errs[0] / 2.5, errs


def test_sqrt_stacked_equals_sequential_and_invalid_is_identity():
    st = enkf.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0), 300)
    z = jnp.array([0.4, 1.2])
    a, ia = enkf.analysis(st, z, (0, 3), jnp.asarray(SIG), True, variant="sqrt")
    b, _ = enkf.analysis(st, z[:1], (0,), jnp.asarray(SIG[:1]), True, variant="sqrt")
    b, _ = enkf.analysis(b, z[1:], (3,), jnp.asarray(SIG[1:]), True, variant="sqrt")
    np.testing.assert_allclose(a.X, b.X, atol=1e-12)
    assert np.abs(np.asarray(a.X - st.X)).max() > 1e-3
    # deterministic sqrt analysis reproduces the KF posterior covariance of the sample prior
    xm, P = enkf.mean_cov(st)
    Hs = np.array([[1.0, 0, 0, 0], [0, 0, 0, 1.0]])
    Pn = np.asarray(P)
    K = Pn @ Hs.T @ np.linalg.inv(Hs @ Pn @ Hs.T + np.diag(SIG**2))
    np.testing.assert_allclose(enkf.mean_cov(a)[1], (np.eye(4) - K @ Hs) @ Pn, atol=1e-10)
    np.testing.assert_allclose(
        enkf.mean_cov(a)[0], np.asarray(xm) + K @ (np.asarray(z) - Hs @ np.asarray(xm)), atol=1e-10
    )
    np.testing.assert_allclose(
        ia.nis,
        (z - Hs @ xm) @ np.linalg.solve(Hs @ Pn @ Hs.T + np.diag(SIG**2), z - Hs @ xm),
        rtol=1e-9,
    )
    c, ic = enkf.analysis(
        st, jnp.array([jnp.nan, 0.0]), (0, 3), jnp.asarray(SIG), False, jax.random.key(1)
    )
    np.testing.assert_array_equal(c.X, st.X)
    assert np.isnan(ic.nis) and np.all(np.isnan(ic.K))


def test_inflation_scales_prior_anomalies():
    st = enkf.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0), 400)
    big = jnp.full((2,), 1e8)  # a measurement with no information leaves the (inflated) prior
    a, _ = enkf.analysis(st, jnp.zeros(2), (0, 1), big, True, variant="sqrt", inflation=1.5)
    np.testing.assert_allclose(enkf.mean_cov(a)[1], 2.25 * enkf.mean_cov(st)[1], rtol=1e-6)
