"""Dryden turbulence (MIL-F-8785C low altitude): intensities by hand, variance and spectrum
independent of the step (exact discretisation), angular gusts driven by their gusts' streams.

Independent truth: the variances are the integrals of the closed-form spectra (scipy.quad of
``dryden.spectrum``, written from the MIL forms, not from the state space); the spectra are
compared with SciPy's Welch estimate of long simulated records. Short scale lengths (overrides,
L_u = L_v = 20 m, L_w = 8 m) keep the records short: the correlation time L/V is then < 1 s, so
4 records of 1200 s hold ~5000 correlation times and the sample variance has a relative
standard error of about 2 % (measured: within 1 % at both steps).
"""

import math

import jax
import numpy as np
import pytest
from scipy import integrate, signal

from urbannav.wind import dryden

V = 30.0
SPAN = 2.9
REC_S = 1200.0
N_REC = 4


@pytest.fixture(scope="module")
def params():
    return dryden.low_altitude(75.0, 30 * dryden.KT, V, SPAN, L_u=20.0, L_v=20.0, L_w=8.0)


def _analytic_var(p):
    return np.array(
        [
            integrate.quad(
                lambda w, i=i: dryden.spectrum(p, np.array([w]))[i, 0], 0, np.inf, limit=400
            )[0]
            for i in range(6)
        ]
    )


@pytest.fixture(scope="module", params=[0.01, 0.002])
def records(request, params):
    dt = request.param
    d = dryden.make_discrete(params, dt)
    n = int(round(REC_S / dt))
    keys = jax.random.split(jax.random.PRNGKey(14), N_REC)
    ys = jax.jit(jax.vmap(lambda k: dryden.sample(d, k, n)))(keys)
    return dt, np.asarray(ys)


def test_levels_and_intensities_by_hand():
    """MIL-F-8785C: sigma_w = 0.1 W20; at h = 50 m = 164.04 ft, sigma_u = sigma_w /
    (0.177 + 0.000823 h)^0.4, L_u = h / (0.177 + 0.000823 h)^1.2, L_w = h."""
    assert dryden.LEVELS_KT == {"light": 15.0, "moderate": 30.0, "severe": 45.0}
    p = dryden.low_altitude(50.0, 30 * dryden.KT, V, SPAN)
    h_ft = 50.0 / 0.3048
    den = 0.177 + 0.000823 * h_ft  # 0.31200
    sw = 0.1 * 30 * 1852 / 3600  # 1.5433 m/s
    assert p.sigma_w == pytest.approx(sw, rel=1e-12)
    assert p.sigma_u == pytest.approx(sw / den**0.4, rel=1e-12)
    assert p.sigma_u == pytest.approx(2.4592, rel=1e-5)  # by hand: 1.54333 / 0.312007^0.4
    assert p.L_u == pytest.approx(h_ft / den**1.2 * 0.3048, rel=1e-12)
    assert p.L_w == pytest.approx(50.0, rel=1e-12)
    # the form's altitude range: below 10 ft the 10 ft values
    assert dryden.low_altitude(1.0, 10.0, V, SPAN) == dryden.low_altitude(
        10 * 0.3048, 10.0, V, SPAN
    )
    # explicit overrides replace the computed values
    q = dryden.low_altitude(50.0, 15.0, V, SPAN, sigma_u=0.7, L_w=12.0)
    assert (q.sigma_u, q.L_w, q.sigma_v) == (0.7, 12.0, p.sigma_v * 15.0 / (30 * dryden.KT))


def test_state_space_variance_equals_sigma(params):
    """The stationary variance of C x (Lyapunov) equals the integral of the closed-form
    spectrum, which for u, v, w is sigma^2 (the spectra's normalisation)."""
    A, B, C = dryden.state_space(params)
    P = dryden.stationary_cov(A, B)
    var_ss = np.diag(C @ P @ C.T)
    var_an = _analytic_var(params)
    np.testing.assert_allclose(var_ss, var_an, rtol=1e-6)
    np.testing.assert_allclose(
        var_an[:3], [params.sigma_u**2, params.sigma_v**2, params.sigma_w**2], rtol=1e-6
    )


def test_record_variance_within_5_percent(params, records):
    dt, ys = records
    var = ys.reshape(-1, 6).var(axis=0)
    ratio = var / _analytic_var(params)
    assert np.all(np.abs(ratio - 1) < 0.05), (dt, ratio)


def test_welch_spectrum_matches_dryden_within_10_percent(params, records):
    """One decade below the Nyquist frequency f_N: [f_N/50, f_N/5] (where the images of the
    aliased spectrum add < 3 %), in 10 log-spaced bands, Welch (Hann, 2^13 samples, one-sided
    density in Hz) against ``2 pi Phi(2 pi f)`` of the closed forms."""
    dt, ys = records
    f, S = signal.welch(ys, fs=1 / dt, nperseg=2**13, axis=1)
    S = S.mean(axis=0)  # (n_f, 6)
    fn = 0.5 / dt
    edges = np.geomspace(fn / 50, fn / 5, 11)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (f >= lo) & (f < hi)
        assert sel.sum() >= 10
        an = 2 * math.pi * dryden.spectrum(params, 2 * math.pi * f[sel])
        ratio = S[sel].mean(axis=0) / an.mean(axis=1)
        assert np.all(np.abs(ratio - 1) < 0.10), (dt, lo, hi, ratio)


def test_angular_gusts_follow_their_own_gusts_streams(params, records):
    """q_g is a filtered copy of w_g and r_g of v_g (same stream): coherence ~ 1 at low
    frequency; against the other linear gusts (independent streams) ~ 0. p_g has its own."""
    dt, ys = records
    y = ys[0]
    f, coh_qw = signal.coherence(y[:, 4], y[:, 2], fs=1 / dt, nperseg=2**12)
    _, coh_rv = signal.coherence(y[:, 5], y[:, 1], fs=1 / dt, nperseg=2**12)
    _, coh_qu = signal.coherence(y[:, 4], y[:, 0], fs=1 / dt, nperseg=2**12)
    _, coh_pw = signal.coherence(y[:, 3], y[:, 2], fs=1 / dt, nperseg=2**12)
    band = (f > 0.05) & (f < 5.0)
    assert coh_qw[band].mean() > 0.99
    assert coh_rv[band].mean() > 0.99
    assert coh_qu[band].mean() < 0.05
    assert coh_pw[band].mean() < 0.05
