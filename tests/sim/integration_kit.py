"""Shared set-ups of the closed-loop integration tests (tests/sim/test_integration_*.py).

Only the stable entry points are used: ``load_scenario`` with ``--set`` strings and
``run_study`` with the session's ``RunnerCache`` (tests/sim/conftest.py), so that studies of one
static structure compile once per test session.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from urbannav.config import load_scenario
from urbannav.states import STATE_NAMES

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper"

#: "noise-free": the schema asks for a positive sigma, so the true sensor noise (and the initial
#: draw of the estimate) is 1e-6 in SI units, five orders below the 0.3 m the aircraft moves
#: in one step.
TINY = 1e-6
#: the filter's GPS sigma (m, m/s): small enough that a fix pulls the estimate onto itself
#: (gain 1 - R/(P+R), R/(P+R) < 1e-3 after 1 s of prediction), large enough for float32.
GPS_FILTER_SIGMA = 1e-3

#: Table 4's AHRS sigmas (deg, deg/s)
AHRS_TABLE4_DEG = {"phi": 2.71, "theta": 1.65, "psi": 8.27, "p": 0.6, "q": 0.6, "r": 0.6}

#: Test 1 (open space, AHRS + ADS + GPS) with every true noise source off: the truth and the
#: measurements are deterministic; the filter keeps the paper's AHRS/ADS sigmas (Table 4).
QUIET_TEST1 = [
    "output.record_every_steps=1",
    *[f"sensors.gps.noise.{k}={TINY}" for k in ("horizontal", "vertical", "V_T")],
    *[
        f"sensors.gps.filter_noise.{k}={GPS_FILTER_SIGMA}"
        for k in ("horizontal", "vertical", "V_T")
    ],
    *[f"sensors.ahrs.noise.{k}={TINY}" for k in ("phi", "theta", "psi", "p", "q", "r")],
    *[f"sensors.ahrs.filter_noise.{k}_deg={v}" for k, v in AHRS_TABLE4_DEG.items()],
    *[f"sensors.ads.noise.{k}={TINY}" for k in ("h", "V_T", "alpha", "beta")],
    *[
        f"sensors.ads.filter_noise.{k}={v}"
        for k, v in (("h", 1.5), ("V_T", 1.0), ("alpha_deg", 1.0), ("beta_deg", 1.0))
    ],
    *[f"vehicle.initial_sigma.{n}={TINY}" for n in STATE_NAMES],
]


def quiet_test1(*sets: str):
    """The noise-free test 1 (20 s, recorded every step) with extra ``--set`` strings."""
    return load_scenario(PAPER / "test1.toml", [*QUIET_TEST1, *sets])


def paper(name: str, *sets: str):
    """A shipped paper scenario (scenarios/paper/NAME.toml), recorded every 20 steps."""
    return load_scenario(PAPER / f"{name}.toml", ["output.record_every_steps=20", *sets])


def expected_fusions(
    rate_hz: float, delay_s: float, duration_s: float, dt_s: float, phase_s: float = 0.0
) -> int:
    """Measurements a sensor delivers to the filter in one flight, from the schedule's
    definition alone: it samples the truth at ``t = phase + n / rate`` (n = 0, 1, ...) on the
    clock ``t = k dt``, k = 1..N (the loop samples the state each step produces; the initial
    state at t = 0 is not measured) and the sample is fused ``delay`` later, if that is within
    the flight. Exact rational arithmetic in steps (rates and times given to 1e-9)."""
    dt = Fraction(dt_s).limit_denominator(10**9)
    period = Fraction(1) / Fraction(rate_hz).limit_denominator(10**9) / dt
    phase = Fraction(phase_s).limit_denominator(10**9) / dt
    delay = Fraction(delay_s).limit_denominator(10**9) / dt
    n_steps = Fraction(duration_s).limit_denominator(10**9) / dt
    period, phase, delay = round(period), round(phase), round(delay)  # whole steps
    count = 0
    n = 0
    while phase + n * period + delay <= n_steps:
        if phase + n * period >= 1:
            count += 1
        n += 1
    return count


def rms_and_se(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS over runs of ``err (run, ...)`` and its relative standard error.

    The Monte Carlo standard error comes from the runs themselves (delta method): with
    ``m = mean(e^2)``, ``SE(m) = std(e^2) / sqrt(n)`` and ``SE(sqrt(m)) / sqrt(m) = SE(m) / (2 m)``
    (``1 / sqrt(2 n)`` for Gaussian errors)."""
    e2 = np.square(err)
    n = e2.shape[0]
    m = e2.mean(axis=0)
    return np.sqrt(m), e2.std(axis=0, ddof=1) / np.sqrt(n) / (2 * m)


_STUDIES: dict[tuple, object] = {}


def study(runners, scenario):
    """``run_study(scenario)`` once per test session (memoised on the resolved scenario), with
    the session's compiled closed loops. Not for ``vehicle.truth_process_noise`` studies, which
    compile their own (the cache keys on the option only since the role-interfaces work;
    test_integration_options.py checks that it does)."""
    from urbannav.config import dump_scenario
    from urbannav.sweeps.point import run_study

    assert not scenario.vehicle.truth_process_noise
    key = (dump_scenario(scenario),)
    if key not in _STUDIES:
        _STUDIES[key] = run_study(scenario, cache=runners)
    return _STUDIES[key]
