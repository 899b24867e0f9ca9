"""``share_suites``: points with different sensor suites share one compiled program, and each
point computes what it computes alone (urbannav.sweeps.share).

Checked on the engine's own path (``urbannav.sweep`` -> tasks -> ``TaskCache`` -> compiled
runner): the paper's test 1 (AHRS, ADS, GPS; open space) and test 4 (no GPS; low canyon, so
the added GPS sits *before* sensors of the point's own in suite order, which moves their
analysis keys unless :func:`urbannav.sim.streams.analysis_key_index` puts it behind them).
"""

from pathlib import Path

import numpy as np
import pytest

import urbannav
from urbannav.sim.streams import analysis_key_index
from urbannav.sweeps.study import study_from_dict
from urbannav.sweeps.tasks import TaskCache

PAPER = Path("scenarios/paper")
FIELDS = ("truth", "estimate", "std", "nees")


def test_analysis_key_index_puts_the_never_available_last():
    np.testing.assert_array_equal(analysis_key_index([False, False, False]), [0, 1, 2])
    np.testing.assert_array_equal(analysis_key_index([False, True, False, True]), [0, 2, 1, 3])
    np.testing.assert_array_equal(analysis_key_index([True, False]), [1, 0])


def _study(kind: str, share: bool) -> dict:
    extra = ["filter.kind=enkf", "filter.particles=200"] if kind == "enkf" else []
    return {
        "name": f"share_{kind}_{share}",
        "base": str(PAPER / "test1.toml"),
        "runs": 2,
        "chunk_runs": 2,
        "share_suites": share,
        "set": ["montecarlo.duration_s=1.5", "montecarlo.precision=float64", *extra],
        "axes": [
            {
                "name": "test",
                "path": "base",
                "values": [str(PAPER / "test1.toml"), str(PAPER / "test4.toml")],
            }
        ],
    }


def test_missing_sensors_are_added_never_available():
    st = study_from_dict(_study("ekf", True))
    s1, s4 = (p.scenario for p in st.points)
    assert set(s1.sensors) == set(s4.sensors)
    assert {n for n, c in s1.sensors.items() if c.availability == "none"} == {
        "imu",
        "lte",
        "vision_left",
        "vision_right",
    }
    assert s4.sensors["gps"].availability == "none"
    # the points' own sensors are untouched
    own = study_from_dict(_study("ekf", False))
    assert own.points[0].scenario.sensors["gps"] == s1.sensors["gps"]
    assert own.points[1].scenario.sensors["lte"] == s4.sensors["lte"]


@pytest.mark.parametrize("kind", ["ekf", "enkf"])
def test_shared_program_gives_each_points_own_results(tmp_path, kind):
    runs = {}
    for share in (False, True):
        cache = TaskCache()
        ds = urbannav.sweep(_study(kind, share), out_dir=tmp_path / str(share), cache=cache)
        runs[share] = (ds, sum(len(r) for r in cache.runners.values()))
    (own, n_own), (shared, n_shared) = runs[False], runs[True]
    assert n_own == 2 and n_shared == 1  # two suites, two programs; shared: one
    for f in FIELDS:
        a, b = np.asarray(own[f]), np.asarray(shared[f])
        assert np.all(np.isfinite(a)) and a.shape == b.shape
        # the same numbers up to rounding (the shared program's arrays are larger)
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f)
    # and the test is not vacuous: the two points differ from each other
    est = np.asarray(own["estimate"])
    assert not np.allclose(est[0], est[1])


def test_a_disabled_sensor_becomes_never_available_with_its_own_settings():
    d = {
        "name": "share_disabled",
        "base": str(PAPER / "test2.toml"),
        "runs": 2,
        "share_suites": True,
        "set": ["montecarlo.duration_s=1.0"],
        "axes": [
            {
                "name": "lte",
                "paths": ["sensors.lte.enabled", "sensors.lte.rate_hz"],
                "values": [[False, 0.5], [True, 0.25]],
            }
        ],
    }
    off, on = (p.scenario for p in study_from_dict(d).points)
    assert off.sensors["lte"].enabled and off.sensors["lte"].availability == "none"
    assert off.sensors["lte"].rate_hz == 0.5  # its own section, not the other point's
    assert on.sensors["lte"].availability is None and on.sensors["lte"].rate_hz == 0.25
    without = dict(d, share_suites=False)
    assert not study_from_dict(without).points[0].scenario.sensors["lte"].enabled
