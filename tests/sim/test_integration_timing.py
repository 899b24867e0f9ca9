"""Delay timing through the engine (issue 18, items 1 and 5).

Noise-free test 1 (integration_kit.QUIET_TEST1: true sensor noise and initial draw 1e-6; the
filter's GPS sigma 1e-3 m), recorded every step, 8 runs of 20 s:

- ``delay_compensation = "naive"`` fuses a delayed fix as if it were current, so right after a
  GPS arrival at step k the position estimate sits on the fix, i.e. on the truth at the
  acquisition step k - 10 (Table 4: 0.1 s at dt = 0.01 s), 3 m behind the aircraft;
- ``delay_compensation = false`` (acquisition mode, the "no delay" column) fuses each fix at its
  acquisition step: the estimate sits on the truth at k;
- every sensor's fusion count is the number of arrivals its rate, delay and phase imply.

A one-step shift of the arrival moves the compared truth by V dt = 0.3 m, ten times the
tolerance used here (0.03 m); the tolerance itself is set by the residual gain R / (P + R) < 1e-3
on innovations of ~3 m and float32 positions near 600 m (6e-5 m resolution).
"""

import numpy as np
import pytest
from integration_kit import expected_fusions, quiet_test1, study

DT = 0.01
DURATION = 20.0
GPS_DELAY_STEPS = 10  # Table 4: GPS delay 0.1 s
GPS_PERIOD_STEPS = 100  # Table 4: GPS 1 Hz
TOL_M = 0.03  # a tenth of V dt (see the module docstring)
POS = [0, 1, 2]  # x_N, x_E, h

#: Table 4 (rate in Hz, delay in s) of test 1's sensors; phases 0 (the scenario sets none)
TABLE4 = {"ahrs": (100.0, 0.0), "ads": (50.0, 0.0), "gps": (1.0, 0.1)}


@pytest.fixture(scope="module")
def naive(runners):
    return study(runners, quiet_test1("filter.delay_compensation=naive", "montecarlo.runs=8"))


@pytest.fixture(scope="module")
def acquisition(runners):
    return study(runners, quiet_test1("filter.delay_compensation=false", "montecarlo.runs=8"))


def _gps_acquisitions() -> np.ndarray:
    """Steps at which the GPS samples the truth: 1 Hz from t = 1 s (t = 0 is not sampled)."""
    return np.arange(GPS_PERIOD_STEPS, int(DURATION / DT) + 1, GPS_PERIOD_STEPS)


def test_naive_fuses_the_truth_at_the_acquisition_step(naive):
    assert naive.sizes["time"] == 2001 and naive.attrs["filter_mode"] == "naive"
    truth, est = naive.truth.values, naive.estimate.values
    acq = _gps_acquisitions()
    arr = acq + GPS_DELAY_STEPS
    arr, acq = arr[arr <= 2000], acq[arr <= 2000]
    assert len(arr) == 19
    # the estimate right after each arrival equals the truth when the fix was taken ...
    np.testing.assert_allclose(est[:, arr][..., POS], truth[:, acq][..., POS], rtol=0, atol=TOL_M)
    # ... which is 3 m behind the aircraft (the naive lag, V x 0.1 s) ...
    lag = truth[:, arr, 0] - est[:, arr, 0]
    np.testing.assert_allclose(lag, 30.0 * 0.1, rtol=0.05)
    # ... and a one-step shift of either end would be seen: the truth moves 0.3 m per step
    step = np.abs(truth[:, acq, 0] - truth[:, acq - 1, 0])
    assert step.min() > 5 * TOL_M


def test_acquisition_mode_fuses_at_the_acquisition_step(acquisition):
    assert acquisition.attrs["filter_mode"] == "acquisition"
    truth, est = acquisition.truth.values, acquisition.estimate.values
    acq = _gps_acquisitions()
    assert len(acq) == 20
    np.testing.assert_allclose(est[:, acq][..., POS], truth[:, acq][..., POS], rtol=0, atol=TOL_M)
    # (between fixes the filter predicts with the truth's own model and noise-free inputs, so
    # the estimate stays on the truth; a fix fused one step late would pull it 0.3 m back)
    step = np.abs(truth[:, acq, 0] - truth[:, acq - 1, 0])
    assert step.min() > 5 * TOL_M


@pytest.mark.parametrize("mode", ["naive", "acquisition"])
def test_fusion_counts_equal_the_schedule(mode, naive, acquisition):
    ds = naive if mode == "naive" else acquisition
    counts = ds.nis_count  # (run, sensor): measurements fused per sensor
    for name, (rate, delay) in TABLE4.items():
        want = expected_fusions(rate, 0.0 if mode == "acquisition" else delay, DURATION, DT)
        got = counts.sel(sensor=name).values
        assert np.all(got == want), (name, want, got)
    # the figures: 19 GPS fixes in 20 s with the delay, 20 without
    assert expected_fusions(1.0, 0.1, 20.0, 0.01) == 19
    assert expected_fusions(1.0, 0.0, 20.0, 0.01) == 20
    # and the LTE of test 4 (0.25 Hz, 4 s, first sample at 1 s: Sec. V.A's "first delayed LTE
    # measurement arrives at the 5 s point") delivers t = 5, 9, 13, 17 s
    assert expected_fusions(0.25, 4.0, 20.0, 0.01, phase_s=1.0) == 4


def test_naive_mode_lags_where_acquisition_mode_does_not(naive, acquisition):
    """Item 5, the direction: the horizontal error right after a fix is V x delay in naive mode,
    nothing in acquisition mode (same noise-free flight)."""
    acq = _gps_acquisitions()[:-1]
    e_naive = np.abs(naive.truth.values[:, acq + 10, 0] - naive.estimate.values[:, acq + 10, 0])
    e_acq = np.abs(acquisition.truth.values[:, acq, 0] - acquisition.estimate.values[:, acq, 0])
    assert e_naive.min() > 2.5 and e_acq.max() < TOL_M
