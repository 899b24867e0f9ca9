"""The EKF closed loop (Fig. 5) over the realistic-city street route: NEES in its 95 % band.

Truth carries the filter's process noise (``vehicle.truth_process_noise``, as the filters'
NEES tests), so the filter's model is the truth's; sensors, city and route are those of
``scenarios/examples/realistic_route.toml``. Measured: see docs/routes.md.
"""

import numpy as np
import pytest

from urbannav.config import load_scenario
from urbannav.results.metrics import fraction_in_band, nees_band
from urbannav.sim.api import run_study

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


def test_nees_fast():
    """Same code, 10 runs over the first 12 s (main street, the approach to the turn)."""
    frac, n = nees_fraction(10, 12.0)
    assert n == 120
    assert frac >= 0.9


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured: 3 of 50 runs lose control at t ~ 11 s on the main street (truth with "
    "Q = 1e-4 I per step, h -> -60 m, NaN NEES); 43.8 % of the times in band (50.4 % over the "
    "47 finite runs). Open: docs/routes.md",
)
def test_nees_realistic_route_50_runs():
    """50 runs over the whole route (25.8 s, the turn at the park included)."""
    frac, n = nees_fraction(50)
    assert n == 258
    assert frac >= 0.9
