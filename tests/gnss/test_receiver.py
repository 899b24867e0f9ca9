"""WLS fix, covariance and DOP: closed form, zero-noise recovery, chi-square of the errors;
coupling helpers."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from urbannav.gnss import coupling, receiver

_fix = jax.jit(receiver.wls_fix)
TRUE = np.array([310.0, -220.0, 85.0])
CLOCK_M = 3.0e4


def sats(n=9, seed=0):
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.deg2rad(rng.uniform(12, 88, n))
    u = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    return TRUE + 2.2e7 * u, el


def test_dop_and_covariance_equal_independent_closed_form():
    S, el = sats()
    mask = np.ones(len(S), bool)
    mask[[2, 5]] = False
    sig = np.asarray(receiver.sigma_el_m(el))
    # independent: rows built from scratch, inverse by numpy's pinv on the used rows only
    d = S[mask] - TRUE
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    G = np.c_[-u, np.ones(mask.sum())]
    W = np.diag(1.0 / sig[mask] ** 2)
    P_ref = np.linalg.pinv(G.T @ W @ G)
    Q_ref = np.linalg.pinv(G.T @ G)
    rho = np.linalg.norm(S - TRUE, axis=1) + CLOCK_M
    fix = _fix(S, rho, sig, mask)
    np.testing.assert_allclose(np.asarray(fix.cov), P_ref, rtol=1e-9)
    dp = fix.dop
    np.testing.assert_allclose(float(dp.gdop), np.sqrt(np.trace(Q_ref)), rtol=1e-9)
    np.testing.assert_allclose(float(dp.pdop), np.sqrt(np.trace(Q_ref[:3, :3])), rtol=1e-9)
    np.testing.assert_allclose(float(dp.hdop), np.sqrt(Q_ref[0, 0] + Q_ref[1, 1]), rtol=1e-9)
    np.testing.assert_allclose(float(dp.vdop), np.sqrt(Q_ref[2, 2]), rtol=1e-9)
    np.testing.assert_allclose(float(dp.tdop), np.sqrt(Q_ref[3, 3]), rtol=1e-9)
    assert int(fix.n_used) == 7 and bool(fix.valid)


def test_zero_noise_fix_recovers_truth_and_masks_garbage():
    S, el = sats(8, seed=1)
    rho = np.linalg.norm(S - TRUE, axis=1) + CLOCK_M
    mask = np.ones(8, bool)
    mask[3] = False
    rho[3] += 5e4  # a masked satellite's garbage must not matter
    fix = _fix(S, rho, np.full(8, 5.0), mask)
    assert np.max(np.abs(np.asarray(fix.pos_m) - TRUE)) < 1e-6
    assert abs(float(fix.clock_m) - CLOCK_M) < 1e-6
    few = _fix(S, rho, np.full(8, 5.0), np.arange(8) < 3)
    assert not bool(few.valid) and int(few.n_used) == 3
    assert np.all(np.isfinite(np.asarray(few.pos_m)))


def test_noisy_fix_errors_match_reported_covariance_chi_square():
    S, el = sats(10, seed=2)
    sig = receiver.sigma_el_m(el)
    mask = jnp.ones(10, bool)
    N = 10_000
    keys = jax.random.split(jax.random.PRNGKey(3), N)

    def one(k):
        rho = receiver.pseudoranges(k, jnp.asarray(S), jnp.asarray(TRUE), CLOCK_M, sig)
        f = receiver.wls_fix(jnp.asarray(S), rho, sig, mask)
        return jnp.r_[f.pos_m - TRUE, f.clock_m - CLOCK_M], f.cov

    err, cov = jax.jit(jax.vmap(one))(keys)
    err, P = np.asarray(err), np.asarray(cov[0])
    nees = np.einsum("ni,ij,nj->n", err, np.linalg.inv(P), err)
    # mean of chi2(4) is 4 with sd sqrt(8/N): 4 sigma band
    assert abs(nees.mean() - 4.0) < 4 * np.sqrt(8.0 / N)
    assert stats.kstest(nees, stats.chi2(4).cdf).pvalue > 1e-3
    # sample covariance vs reported, elementwise within 5 standard errors
    C = np.cov(err.T)
    se = np.sqrt((P**2 + np.outer(np.diag(P), np.diag(P))) / N)
    assert np.all(np.abs(C - P) < 5 * se)


def test_loose_and_tight_measurement_models():
    S, el = sats(7, seed=4)
    rho = np.linalg.norm(S - TRUE, axis=1) + CLOCK_M
    sig = receiver.sigma_el_m(el)
    rec = np.ones(7, bool)
    rec[1] = False
    fix = _fix(S, rho, sig, rec)
    x = np.zeros(12)
    x[:3] = TRUE
    z, s, valid, aux = jax.jit(coupling.loose_measurement)(fix)
    np.testing.assert_allclose(np.asarray(coupling.loose_h(x, aux)), np.asarray(z), atol=1e-6)
    assert bool(valid) and np.all(np.asarray(s) == 1)
    # whitened: L^-1 R L^-T = I
    Li = np.asarray(aux.L_inv)
    np.testing.assert_allclose(Li @ np.asarray(fix.cov[:3, :3]) @ Li.T, np.eye(3), atol=1e-9)
    tight = jax.jit(coupling.tight_measurement)
    zt, st, vt, auxt = tight(S, rho, sig, rec, el)
    np.testing.assert_allclose(np.asarray(coupling.tight_h(x, auxt)), np.asarray(zt), atol=1e-6)
    assert bool(vt) and int(np.sum(auxt.rows)) == 5
    # the clock cancels: tight h does not depend on it and the rows carry geometry
    H = np.asarray(jax.jit(jax.jacfwd(coupling.tight_h))(jnp.asarray(x), auxt))
    assert np.linalg.matrix_rank(H[:, :3]) == 3 and np.all(H[:, 3:] == 0)
    # 2 satellites: one difference, still valid
    two = np.arange(7) < 2
    assert bool(tight(S, rho, sig, two, el)[2])
