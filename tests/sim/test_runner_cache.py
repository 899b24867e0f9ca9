"""``RunnerCache`` keeps at most ``max_runners`` compiled closed loops, least recently used out
first: each compiled program holds hundreds of the process's memory mappings (800-1,700 for the
paper's closed loops, measured per test in the suite), and past Linux's ``vm.max_map_count``
the process dies inside XLA. A dropped structure gets a new runner that computes the same runs
as the first."""

from __future__ import annotations

import numpy as np
import pytest

from urbannav.bench import _scenario
from urbannav.sim.montecarlo import compute_runs
from urbannav.sim.runners import MAX_RUNNERS, RunnerCache, structure_key
from urbannav.sim.setup import build_model

SHORT = ["montecarlo.duration_s=0.2", "output.record_every_steps=5"]


@pytest.fixture(scope="module")
def models():
    """Three structures of paper test 1 (EKF, UKF, ENKF), 20 steps each."""
    out = [build_model(_scenario([*SHORT, f"filter.kind={k}"])) for k in ("ekf", "ukf", "enkf")]
    assert len({structure_key(m) for m in out}) == 3
    return out


def test_least_recently_used_runner_is_dropped(models):
    ekf, ukf, enkf = models
    cache = RunnerCache(store=False, max_runners=2)
    first_ukf, first_ekf = cache.get(ukf), cache.get(ekf)
    assert cache.get(ukf) is first_ukf  # a hit, and now the most recent
    cache.get(enkf)  # a third structure: the EKF's runner (least recently used) goes
    assert len(cache) == 2
    assert cache.get(ukf) is first_ukf
    again = cache.get(ekf)
    assert again is not first_ekf and len(cache) == 2
    # the new runner of a dropped structure computes the same runs
    np.testing.assert_array_equal(
        compute_runs(again, ekf, 7, 0, 2)["estimate"],
        compute_runs(first_ekf, ekf, 7, 0, 2)["estimate"],
    )


def test_default_bound_and_bad_bound():
    assert RunnerCache(store=False).max_runners == MAX_RUNNERS
    with pytest.raises(ValueError, match="max_runners"):
        RunnerCache(store=False, max_runners=0)
