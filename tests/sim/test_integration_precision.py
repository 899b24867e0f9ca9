"""``montecarlo.precision = "float64"`` computes and stores float64 (issue 18, item 1).

The defect this guards against: JAX computes in float32 unless its 64-bit mode is on, and an
array asked for as float64 then silently comes back as float32, so ``urbannav run ... --set
montecarlo.precision=float64`` used to write ``dtype = float64`` beside float32 arrays. The
tests enable the mode for themselves (tests/conftest.py), so the commands are exercised in a
child process that starts without it (tests/sim/precision_driver.py).

"Really float64" is checked on the values, not on the dtype: a float32 computation stored as
float64 round-trips exactly through float32, a float64 one does not.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from integration_kit import ROOT, paper, quiet_test1, rms_and_se, study

from urbannav.results.metrics import estimation_error
from urbannav.results.store import read_result
from urbannav.sweeps import open_result

DRIVER = Path(__file__).with_name("precision_driver.py")
Z = 2.5
SWEEP_RUNS = 16


def _not_float32(a: np.ndarray) -> float:
    """Share of the finite, non-zero entries of ``a`` that float32 cannot represent."""
    a = np.asarray(a, dtype=np.float64)
    a = a[np.isfinite(a) & (a != 0)]
    return float(np.mean(a.astype(np.float32).astype(np.float64) != a))


def _child(out: Path, *flags: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    env["JAX_PLATFORMS"] = "cpu"
    # one compiled program, three uses (run, in-process sweep, the worker): cache it on disk
    env["JAX_COMPILATION_CACHE_DIR"] = str(out / "jax-cache")
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    p = subprocess.run(
        [sys.executable, str(DRIVER), str(out), str(ROOT), *flags],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out / "driver.json").read_text())


@pytest.fixture(scope="module")
def child(tmp_path_factory):
    out = tmp_path_factory.mktemp("x32-process")
    return out, _child(out)


def test_run_float64_computes_and_stores_float64(child):
    out, res = child
    assert res["x64_at_start"] is False  # the child really starts in float32 mode
    assert res["run_rc"] == 0
    ds = read_result(out / "run64")
    assert ds.attrs["dtype"] == "float64"
    for v in ("truth", "estimate", "std", "nees"):
        assert ds[v].dtype == np.float64, v
        assert _not_float32(ds[v].values) > 0.9, v
    assert res["x64_after_run"] is False  # switched on for the study only


def test_a_model_built_in_float32_mode_is_refused(child):
    _, res = child
    line = res["refused"]
    assert line is not None and line.startswith("error: montecarlo.precision:"), line
    assert "float32" in line and "\n" not in line


def test_sweep_float64_in_process_equals_the_run(child):
    out, res = child
    assert res["sweep_rc"] == 0
    sw = open_result(out / "sweep64")
    run = read_result(out / "run64")
    for v in ("truth", "estimate", "std", "nees"):
        a = sw[v].isel(q=0).values
        assert _not_float32(a) > 0.9, v
        # run i's key depends on the seed and i alone: the sweep's runs are the run's first 16
        np.testing.assert_array_equal(a, run[v].values[:SWEEP_RUNS], err_msg=v)


@pytest.mark.slow
def test_sweep_float64_on_a_dask_worker_equals_the_run(tmp_path):
    """The worker's payload asks for the 64-bit mode (covered in-process by the test above:
    the same compute_task)."""
    res = _child(tmp_path, "--dask")
    assert res["dask_rc"] == 0
    sw = open_result(tmp_path / "dask64")
    run = read_result(tmp_path / "run64")
    for v in ("truth", "estimate", "std", "nees"):
        np.testing.assert_array_equal(sw[v].isel(q=0).values, run[v].values[:SWEEP_RUNS])


def test_reproduce_turns_float64_on_for_its_worker_threads(child):
    _, res = child
    assert res["x64_before_reproduce"] is False
    assert res["reproduce_enables"] is True
    assert res["thread_dtype"] == "float64"


def test_float64_agrees_with_float32_within_monte_carlo_error(child, runners):
    """Test 1, EKF (delay): 64 float64 runs (the child's) against 128 float32 runs. The two
    precisions draw different noise from the same keys, so they agree only statistically: final
    RMS x_N, x_E within Z combined standard errors, and the time-mean NEES likewise."""
    out, _ = child
    d64 = read_result(out / "run64")
    d32 = study(runners, paper("test1", "montecarlo.runs=128"))
    assert d32.estimate.dtype == np.float32
    e64 = estimation_error(d64.truth.values, d64.estimate.values)[:, -1, :2]
    e32 = estimation_error(d32.truth.values, d32.estimate.values)[:, -1, :2]
    (r64, s64), (r32, s32) = rms_and_se(e64), rms_and_se(e32)
    rel = np.abs(r64 - r32) / np.sqrt((s64 * r64) ** 2 + (s32 * r32) ** 2)
    assert np.all(rel <= Z), (r64, r32, rel)
    n64, n32 = d64.nees.values.mean(axis=1), d32.nees.values.mean(axis=1)  # per run
    se = np.hypot(n64.std(ddof=1) / np.sqrt(n64.size), n32.std(ddof=1) / np.sqrt(n32.size))
    assert abs(n64.mean() - n32.mean()) <= Z * se, (n64.mean(), n32.mean(), se)
    assert not np.array_equal(d64.estimate.values[:64], d32.estimate.values[:64])


def test_noise_free_flight_is_close_in_both_precisions_but_not_identical(runners):
    """Where no noise enters (integration_kit.QUIET_TEST1, acquisition mode) the two precisions
    fly the same flight: each state agrees within the float32 rounding of n = 2000 steps,
    ``n u max(|x|, 1)`` with the unit roundoff u = 2^-24 (x_N at 600 m: 0.072 m, measured
    0.012 m; the angles and rates: 1.2e-4, measured at most 2.7e-5), yet not bit for bit."""
    sets = ("filter.delay_compensation=false", "montecarlo.runs=8")
    d32 = study(runners, quiet_test1(*sets))
    d64 = study(runners, quiet_test1(*sets, "montecarlo.precision=float64"))
    assert (d32.attrs["dtype"], d64.attrs["dtype"]) == ("float32", "float64")
    assert d32.truth.dtype == np.float32 and d64.truth.dtype == np.float64
    n_steps = d64.sizes["time"] - 1
    u = float(np.finfo(np.float32).eps) / 2
    for v in ("truth", "estimate"):
        a32, a64 = d32[v].values.astype(np.float64), d64[v].values
        tol = n_steps * u * np.maximum(np.abs(a64).max(axis=(0, 1)), 1.0)
        err = np.abs(a32 - a64).max(axis=(0, 1))
        assert np.all(err <= tol), (v, err, tol)
        assert err.max() > 0, v
        assert _not_float32(a64) > 0.9, v
