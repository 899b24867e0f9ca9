"""The EKF closed loop (Fig. 5) over the realistic-city street route: NEES in its 95 % band.

Truth carries the filter's process noise (``vehicle.truth_process_noise``, as the filters'
NEES tests), so the filter's model is the truth's; sensors, city and route are those of
``scenarios/examples/realistic_route.toml``. Measured: see docs/routes.md.
"""

import numpy as np

from urbannav.config import load_scenario
from urbannav.results.metrics import fraction_in_band, nees_band
from urbannav.sweeps.point import run_study

EXAMPLE = "scenarios/examples/realistic_route.toml"


def nees_fraction(runs: int, duration_s: float | None = None, *extra: str) -> tuple[float, int]:
    """Share of the recorded times whose run-averaged NEES lies in the 95 % band."""
    sets = [
        f"montecarlo.runs={runs}",
        "montecarlo.chunk_runs=50",
        "vehicle.truth_process_noise=true",
        *extra,
    ]
    if duration_s is not None:
        sets.append(f"montecarlo.duration_s={duration_s}")
    sc = load_scenario(EXAMPLE, sets)
    ds = run_study(sc)
    nees = np.asarray(ds["nees"], float)  # (run, time)
    band = nees_band(runs)
    return fraction_in_band(nees.mean(axis=0)[1:], band), nees.shape[1] - 1


def test_nees_realistic_route_50_runs():
    """50 runs over the whole route (25.8 s: the main street, the turn at the park, the street
    east), truth driven by the filter's own Q = 1e-6 I per step (a model the filter matches).

    Measured (2-core CPU): 99.2 % of the 258 recorded times in the band [10.68, 13.40], mean
    NEES 11.98, no run lost. With the paper's Q = 1e-4 I as the truth's noise 3 of 50 runs
    lose control at t ~ 11 s (a random walk of 0.1 rad/s per sqrt(s) on p, q, r is not a
    flyable atmosphere), see docs/routes.md."""
    frac, n = nees_fraction(50, None, "filter.process_noise=1e-6")
    assert n == 258
    assert frac >= 0.9
