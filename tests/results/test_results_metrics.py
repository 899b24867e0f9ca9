"""Monte Carlo metrics (urbannav.results.metrics) against hand computations.

The chi-square quantiles are computed here without SciPy: for an even number of degrees of
freedom k = 2m the CDF has the closed form 1 - exp(-x/2) sum_{j<m} (x/2)^j / j! (evaluated in
log space), inverted by bisection; for k = 1 the quantile is the square of a normal quantile
(``statistics.NormalDist``).
"""

import math
from statistics import NormalDist

import numpy as np
import pytest

from urbannav.results import metrics
from urbannav.states import STATE_NAMES

#: The angle states of Eq. 1, written out here (not read from urbannav.states.ANGLE_STATES).
ANGLES = ("alpha", "beta", "phi", "theta", "psi")
IDX = {n: i for i, n in enumerate(STATE_NAMES)}


def _chi2_cdf_even(x: float, k: int) -> float:
    assert k % 2 == 0 and x > 0
    m, h = k // 2, x / 2
    logs = [j * math.log(h) - math.lgamma(j + 1) - h for j in range(m)]
    top = max(logs)
    upper = math.exp(top) * sum(math.exp(v - top) for v in logs)  # P(X > x)
    return 1.0 - upper


def _chi2_ppf_even(p: float, k: int) -> float:
    lo, hi = 1e-12, 10.0 * k + 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _chi2_cdf_even(mid, k) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- estimation_error
@pytest.mark.parametrize("name", ANGLES)
def test_angle_error_wraps_across_plus_minus_pi(name):
    i = IDX[name]
    truth = np.zeros((4, 1, 12))
    est = np.zeros((4, 1, 12))
    # run 0: truth just below +pi, estimate just above -pi: the error is +0.2, not -2 pi + 0.2
    truth[0, 0, i], est[0, 0, i] = math.pi - 0.1, -math.pi + 0.1
    # run 1: the mirror image: -0.2
    truth[1, 0, i], est[1, 0, i] = -math.pi + 0.1, math.pi - 0.1
    # run 2: a whole turn apart plus 0.3: 0.3
    truth[2, 0, i], est[2, 0, i] = 0.5, 0.5 + 2 * math.pi + 0.3
    # run 3: exactly -pi apart: the half-open interval (-pi, pi] gives +pi
    truth[3, 0, i], est[3, 0, i] = math.pi, 0.0
    e = metrics.estimation_error(truth, est)
    np.testing.assert_allclose(e[:, 0, i], [0.2, -0.2, 0.3, math.pi], atol=1e-12)
    assert e[3, 0, i] > 0  # not -pi
    others = [j for j in range(12) if j != i]
    assert np.all(e[..., others] == 0.0)


def test_only_the_angle_states_wrap():
    rng = np.random.default_rng(5)
    truth = rng.uniform(-10, 10, (3, 4, 12))
    big = 2 * math.pi + 0.25  # would wrap to 0.25 if treated as an angle
    est = truth + big
    e = metrics.estimation_error(truth, est)
    for n, i in IDX.items():
        want = 0.25 if n in ANGLES else big
        np.testing.assert_allclose(e[..., i], want, atol=1e-9, err_msg=n)
    # every angle error lies in (-pi, pi]
    est2 = truth + rng.uniform(-20, 20, truth.shape)
    e2 = metrics.estimation_error(truth, est2)
    a = e2[..., [IDX[n] for n in ANGLES]]
    assert np.all(a > -math.pi) and np.all(a <= math.pi)
    # and equals the raw difference modulo 2 pi
    raw = (est2 - truth)[..., [IDX[n] for n in ANGLES]]
    np.testing.assert_allclose(np.cos(a), np.cos(raw), atol=1e-9)
    np.testing.assert_allclose(np.sin(a), np.sin(raw), atol=1e-9)


def test_estimation_error_does_not_touch_its_inputs():
    truth = np.full((1, 1, 12), 3.0)
    est = np.full((1, 1, 12), -3.0)
    metrics.estimation_error(truth, est)
    assert np.all(truth == 3.0) and np.all(est == -3.0)


# --------------------------------------------------------------------------- rms, sigma
def test_rms_over_runs_by_hand():
    err = np.array([[[1.0, 2.0], [0.0, -1.0]], [[-3.0, 2.0], [4.0, 1.0]]])  # (run 2, time 2, 2)
    got = metrics.rms_over_runs(err)
    assert got.shape == (2, 2)
    np.testing.assert_allclose(got, [[math.sqrt(5.0), 2.0], [math.sqrt(8.0), 1.0]], rtol=1e-15)
    # a NaN run (a failed task) is not silently dropped
    err[1, 0, 0] = np.nan
    assert np.isnan(metrics.rms_over_runs(err)[0, 0])


def test_mean_sigma_is_a_mean_square_average():
    std = np.array([[[3.0]], [[4.0]]])
    np.testing.assert_allclose(metrics.mean_sigma(std), [[math.sqrt(12.5)]], rtol=1e-15)


# --------------------------------------------------------------------------- NEES band
def test_nees_band_one_run_two_dof_is_exponential():
    # chi2(2) is exponential with mean 2: ppf(p) = -2 ln(1 - p)
    lo, hi = metrics.nees_band(1, dof=2, prob=0.95)
    assert lo == pytest.approx(-2 * math.log(0.975), rel=1e-12)
    assert hi == pytest.approx(-2 * math.log(0.025), rel=1e-12)


def test_nees_band_one_dof_is_a_squared_normal():
    # the 99 % band is [chi2_1 ppf(0.005), ppf(0.995)]; P(Z^2 < z^2) = 2 Phi(z) - 1
    lo, hi = metrics.nees_band(1, dof=1, prob=0.99)
    z = NormalDist().inv_cdf((1 + 0.995) / 2)
    assert hi == pytest.approx(z * z, rel=1e-9)
    z_lo = NormalDist().inv_cdf((1 + 0.005) / 2)
    assert lo == pytest.approx(z_lo * z_lo, rel=1e-9)


@pytest.mark.parametrize(("runs", "dof", "prob"), [(5, 12, 0.95), (50, 4, 0.95), (500, 12, 0.99)])
def test_nees_band_against_the_even_dof_closed_form(runs, dof, prob):
    k = runs * dof
    lo, hi = metrics.nees_band(runs, dof=dof, prob=prob)
    assert lo == pytest.approx(_chi2_ppf_even((1 - prob) / 2, k) / runs, rel=1e-9)
    assert hi == pytest.approx(_chi2_ppf_even((1 + prob) / 2, k) / runs, rel=1e-9)
    assert lo < dof < hi


def test_nees_band_default_is_the_twelve_states():
    lo, hi = metrics.nees_band(20)
    assert lo == pytest.approx(_chi2_ppf_even(0.025, 240) / 20, rel=1e-9)
    assert hi == pytest.approx(_chi2_ppf_even(0.975, 240) / 20, rel=1e-9)


def test_nees_band_covers_simulated_consistent_errors():
    # 4000 trials of a run-averaged NEES over 10 runs of 12 standard normal errors: about 95 %
    # of the averages fall in the band (binomial standard error 0.0034; 5-sigma tolerance)
    rng = np.random.default_rng(2016)
    nees = np.sum(rng.standard_normal((4000, 10, 12)) ** 2, axis=2).mean(axis=1)
    share = metrics.fraction_in_band(nees, metrics.nees_band(10, dof=12, prob=0.95))
    assert abs(share - 0.95) < 5 * math.sqrt(0.95 * 0.05 / 4000)


def test_fraction_in_band_counts_the_ends_as_inside():
    assert metrics.fraction_in_band(np.array([0.0, 1.0, 1.5, 2.0, 3.0]), (1.0, 2.0)) == 0.6
    assert metrics.fraction_in_band(np.array([5.0]), (1.0, 2.0)) == 0.0
