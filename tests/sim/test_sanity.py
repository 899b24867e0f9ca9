"""Sanity with independent meaning (Sec. V): metres with GPS in open space, larger errors
without GPS in a canyon, and the ENKF's lower initial error."""

from pathlib import Path

import numpy as np

from urbannav.config import load_scenario
from urbannav.sweeps.point import run_study

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"
REC = ["output.record_every_steps=20"]


def test_open_space_gps_error_is_metres(runners):
    """GPS at 3.67 m (Table 5) fused at 1 Hz over 20 s: RMS horizontal error of order 1 m."""
    s = load_scenario(PAPER / "test1.toml", ["montecarlo.runs=24", *REC])
    ds = run_study(s, cache=runners)
    for st in ("x_N", "x_E"):
        r = float(ds.rms_final.sel(state=st))
        assert 0.2 < r < 4.0, (st, r)


def test_removing_gps_from_the_canyon_makes_it_worse(runners):
    """Same seeds (common random numbers): only the GPS differs between the two studies."""
    base = ["montecarlo.runs=24", *REC]
    with_gps = run_study(load_scenario(PAPER / "test3.toml", base), cache=runners)
    without = run_study(
        load_scenario(PAPER / "test3.toml", [*base, "sensors.gps.enabled=false"]), cache=runners
    )
    half = with_gps.sizes["time"] // 2
    e_with = float(np.hypot(*with_gps.rms_error.sel(state=["x_N", "x_E"]).values[half:].T).mean())
    e_without = float(np.hypot(*without.rms_error.sel(state=["x_N", "x_E"]).values[half:].T).mean())
    assert e_without > 1.05 * e_with, (e_with, e_without)


def test_enkf_initial_error_below_ekf(runners):
    """Sec. V.A: one draw from N(x0, P0) per EKF run vs the mean of N draws per ENKF run:
    the ENKF's initial RMS is ~1/sqrt(N) of the EKF's."""
    sets = ["montecarlo.runs=16", *REC]
    ekf = run_study(load_scenario(PAPER / "test1.toml", sets), cache=runners)
    enkf = run_study(
        load_scenario(PAPER / "test1.toml", [*sets, "filter.kind=enkf", "filter.particles=100"]),
        cache=runners,
    )
    for st in ("x_N", "x_E", "h"):
        e0 = float(ekf.rms_error.sel(state=st)[0])
        n0 = float(enkf.rms_error.sel(state=st)[0])
        assert 0.5 < e0 < 1.6  # sigma 1 m (Table 8), 16 runs
        assert n0 < 0.35 * e0, (st, e0, n0)
