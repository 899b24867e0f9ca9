"""The EKF closed loop of tests 1 and 4 against independent expectations (issue 18, item 1).

Two configurations, delay compensation by cloning (the "EKF delay" column), 20 s, seed 2016:

- **matched**: the truth carries the filter's own process noise (``vehicle.truth_process_noise``
  with ``filter.process_noise = 1e-7``: Q of the filter = Q of the truth; R and P0 match already),
  so a correct filter is consistent: its NEES is chi-square and its sigma is its RMS error.
  (With the paper's Q = 1e-4 I in the truth the aircraft tumbles: 0.57 deg of attitude noise a
  step.) 64 runs each.
- **paper**: the shipped scenarios (noise-free truth, Q = 1e-4 I in the filter, Sec. IV.C), whose
  final RMS is compared with Tables 9-10. 128 runs of test 1, 64 of test 4.

Monte Carlo bands come from the runs themselves: the RMS's relative standard error is
``std(e^2) / (2 mean(e^2) sqrt(n))`` (integration_kit.rms_and_se, delta method); a check allows
Z = 2.5 standard errors.
"""

import numpy as np
import pytest
from integration_kit import paper, rms_and_se, study

from urbannav.results.metrics import estimation_error, nees_band
from urbannav.sweeps.point import run_study

Z = 2.5
MATCHED_RUNS = 64
PAPER_RUNS = {"test1": 128, "test4": 64}
#: Tables 9 (test 1, open space no LTE) and 10 (test 4, low canyon, vision-OF, no GPS), column
#: "EKF (delay)": RMS position error at t = 20 s, x_N / x_E in m (the paper's own numbers).
PAPER_EKF_DELAY = {"test1": (0.66, 1.24), "test4": (1.01, 2.06)}
#: Model margin: the range of ours / paper over all eight EKF cells of Tables 9-10 measured at
#: the paper's scale (500 runs; docs/paper-scale-results.md): 0.86 (test 3, x_N) to 1.07
#: (test 2, x_E). It already holds both 500-run Monte Carlo errors; the band adds ours at n runs.
MARGIN = (0.86, 1.07)


#: test 4 repeats test 1's checks (same functions) with LTE, IMU and vision instead of GPS, for
#: two more compiled programs (about 70 s here): kept out of the default run
TESTS = ["test1", pytest.param("test4", marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=TESTS)
def matched(request):
    s = paper(
        request.param,
        f"montecarlo.runs={MATCHED_RUNS}",
        "vehicle.truth_process_noise=true",
        "filter.process_noise=1e-7",
    )
    # its own compiled loop (see integration_kit.study)
    return request.param, run_study(s)


@pytest.fixture(scope="module", params=TESTS)
def shipped(request, runners):
    name = request.param
    return name, study(runners, paper(name, f"montecarlo.runs={PAPER_RUNS[name]}"))


def _final_xy_error(ds):
    return estimation_error(ds.truth.values, ds.estimate.values)[:, -1, :2]


def test_matched_nees_time_average_is_in_its_chi_square_band(matched):
    """A consistent filter's NEES over 12 states is chi2(12) per run; the run average at one
    time is chi2(12 n) / n (``nees_band``: 95 %, 64 runs: [10.83, 13.23]). The time average
    of correlated values varies no more than one time's value, so the one-time band is a
    conservative band for it."""
    name, ds = matched
    assert np.all(np.isfinite(ds.nees.values))
    nees = float(ds.nees.values.mean())
    lo, hi = nees_band(ds.sizes["run"])
    assert lo <= nees <= hi, (name, nees, (lo, hi))


def test_matched_rms_error_equals_the_filters_sigma(matched):
    """RMS error over runs against the filter's own 1-sigma at t = 20 s (x_N, x_E): ratio 1
    within Z standard errors of the RMS (the EKF's sigma hardly varies between runs: its
    Monte Carlo error is neglected)."""
    name, ds = matched
    rms, se = rms_and_se(_final_xy_error(ds))
    sigma = ds.sigma_rms.isel(time=-1).values[:2]
    ratio = rms / sigma
    assert np.all(np.abs(ratio - 1) <= Z * se), (name, ratio, se)


def test_shipped_filter_is_conservative(shipped):
    """The shipped filter assumes Q = 1e-4 I that the noise-free truth lacks, so it believes
    itself worse than it is: its time-averaged NEES sits below the chi-square band (measured
    7.8 and 8.0 against a lower bound of 11.2 and 10.8)."""
    name, ds = shipped
    nees = float(ds.nees.values.mean())
    lo, _ = nees_band(ds.sizes["run"])
    assert nees < lo, (name, nees, lo)


def test_final_rms_matches_the_paper(shipped):
    """Tables 9-10, EKF (delay), within the model margin widened by Z standard errors of ours:
    ``MARGIN[0] - Z se <= ours / paper <= MARGIN[1] + Z se``. Tripling the GPS sigma gives
    ours / paper of 1.38 / 1.40 (x_N / x_E) in test 1 and must fail here."""
    name, ds = shipped
    rms, se = rms_and_se(_final_xy_error(ds))
    ratio = rms / np.asarray(PAPER_EKF_DELAY[name])
    lo, hi = MARGIN[0] - Z * se, MARGIN[1] + Z * se
    assert np.all((lo <= ratio) & (ratio <= hi)), (name, rms, ratio, lo, hi)
