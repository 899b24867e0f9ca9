"""Aircraft dispersions (issue 32, item 4): the per-run draws of the true aircraft against their
stated distribution, and the model-based EKF's consistency once its model is no longer exact.

Independent truth: the moments of a standard normal clipped at +-c (closed form:
``Var = 1 - 2 c phi(c) - 2 (1 - c^2) Phi(-c)``); a zero sigma gives the nominal values bit for
bit; in the closed loop the filter's NEES with a dispersed aircraft is above its 95 % band and
above the nominal aircraft's (the paper's exact-model filter sits below it on test 1).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from urbannav.config import load_scenario
from urbannav.errors import InputError
from urbannav.states import STATE_NAMES
from urbannav.vehicle.dispersion import CLIP_SIGMA, dispersion_arrays, draw
from urbannav.vehicle.params import AircraftParams, aircraft

ROOT = Path(__file__).resolve().parents[2]


def _clipped_var(c: float) -> float:
    return 1.0 - 2.0 * c * norm.pdf(c) - 2.0 * (1.0 - c * c) * norm.cdf(-c)


def test_draws_follow_the_stated_distribution():
    p = jax.tree_util.tree_map(jnp.float64, aircraft())
    x0 = jnp.arange(12.0)
    rel = {"mass_kg": 0.1, "CL_alpha": 0.3}
    sd_x = {"x_N": 2.0, "psi": 0.05}
    disp = dispersion_arrays(rel, 0.2, sd_x, STATE_NAMES, jnp.float64)
    n = 40_000
    keys = jax.random.split(jax.random.PRNGKey(11), n)
    true, x0s, thrust = jax.jit(jax.vmap(lambda k: draw(p, x0, disp, k)))(keys)
    v = _clipped_var(CLIP_SIGMA)
    for name, s in (*rel.items(), ("thrust", 0.2)):
        f = (
            np.asarray(thrust)
            if name == "thrust"
            else np.asarray(getattr(true, name)) / getattr(p, name)
        )
        se_mean = s * math.sqrt(v / n)
        assert abs(f.mean() - 1.0) < 4 * se_mean, name
        # the variance's standard error: sqrt((m4 - v^2) / n), m4 <= 3 for a clipped normal
        assert abs(f.var() / s**2 - v) < 4 * math.sqrt(3.0 / n), name
        assert np.all(np.abs(f - 1.0) <= s * CLIP_SIGMA + 1e-12), name  # clipped at 3 sigma
    # the fields not drawn are the nominal ones, bit for bit; so is the state without a sigma
    for name in AircraftParams._fields:
        if name not in rel:
            assert np.all(np.asarray(getattr(true, name)) == np.asarray(getattr(p, name))), name
    xs = np.asarray(x0s)
    for j, name in enumerate(STATE_NAMES):
        if name in sd_x:
            assert abs(xs[:, j].std() / sd_x[name] - 1.0) < 4 / math.sqrt(2 * n), name
        else:
            assert np.all(xs[:, j] == float(x0[j])), name


def test_zero_sigmas_are_the_nominal_aircraft():
    p = jax.tree_util.tree_map(jnp.float64, aircraft())
    x0 = jnp.linspace(-1, 1, 12)
    disp = dispersion_arrays({}, 0.0, {}, STATE_NAMES, jnp.float64)
    true, x0_t, f = draw(p, x0, disp, jax.random.PRNGKey(0))
    assert all(np.asarray(a) == np.asarray(b) for a, b in zip(true, p, strict=True))
    assert np.array_equal(np.asarray(x0_t), np.asarray(x0)) and float(f) == 1.0


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        (["vehicle.dispersion.relative.mass_kg=-0.1"], "vehicle.dispersion.relative.mass_kg"),
        (["vehicle.dispersion.relative.mass_kg=0.5"], "vehicle.dispersion.relative.mass_kg"),
        (["vehicle.dispersion.relative.g_mps2=0.1"], "vehicle.dispersion.relative.g_mps2"),
        (["vehicle.dispersion.thrust=-0.1"], "vehicle.dispersion.thrust"),
        (["vehicle.dispersion.initial_state.x_N=nan"], "vehicle.dispersion.initial_state.x_N"),
        (["vehicle.dispersion.initial_state.q_N=1"], "vehicle.dispersion.initial_state.q_N"),
    ],
)
def test_bad_dispersions_name_the_field(sets, field):
    with pytest.raises(InputError) as e:
        load_scenario(ROOT / "scenarios" / "paper" / "test1.toml", sets)
    assert e.value.field == field


def test_a_dispersed_aircraft_takes_the_ekf_out_of_its_band(runners):
    """Test 1, 8 runs of 10 s: the truth of every run is its own aircraft (the filter's is
    the nominal one); the filter's NEES, time-averaged over the runs, is above the 95 % band
    most of the flight with the dispersion and never with the nominal aircraft."""
    from urbannav.sweeps.point import run_study

    path = ROOT / "scenarios" / "paper" / "test1.toml"
    base = ["montecarlo.duration_s=10", "montecarlo.runs=8", "output.record_every_steps=50"]
    disp = [
        "vehicle.dispersion.relative.mass_kg=0.1",
        "vehicle.dispersion.relative.CL_alpha=0.2",
        "vehicle.dispersion.relative.Cm_alpha=0.2",
        "vehicle.dispersion.relative.CD0=0.3",
        "vehicle.dispersion.relative.Jy_kgm2=0.2",
        "vehicle.dispersion.thrust=0.15",
    ]
    out = {}
    for name, sets in (("nominal", base), ("dispersed", [*base, *disp])):
        ds = run_study(load_scenario(path, sets), cache=runners)
        lo, hi = (
            json.loads(ds.attrs["nees_band_95"])
            if isinstance(ds.attrs["nees_band_95"], str)
            else ds.attrs["nees_band_95"]
        )
        nm = ds.nees_mean.values[1:]  # after the start
        out[name] = (float(np.mean(nm > hi)), float(nm.mean()), ds)
    assert out["dispersed"][0] > 0.5, out["dispersed"][:2]
    assert out["nominal"][0] == 0.0, out["nominal"][:2]
    assert out["dispersed"][1] > 1.5 * out["nominal"][1]
    # the runs' truths start at the nominal x0 (no initial-state sigma) and then part ways
    truth = out["dispersed"][2].truth.values
    assert np.all(truth[:, 0] == truth[0, 0])
    # each run's own aircraft holds its altitude differently (measured: 0.57 m against 0.15 m
    # across the runs at 10 s)
    assert np.std(truth[:, -1, 2]) > 2 * np.std(out["nominal"][2].truth.values[:, -1, 2])
