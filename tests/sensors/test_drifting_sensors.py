"""Sensors whose errors have memory (issue 32, item 2): the barometer's and the magnetometer's
drifting errors through the engine's sensor stage (``sensors.stage.sense`` with the state the
closed loop carries), and in the closed loop.

Independent truth: the autocovariance of a turn-on offset plus a stationary first-order
Gauss-Markov bias plus white noise, ``C(n) = s_c^2 + s_b^2 exp(-n T / tau) + [n = 0] s_w^2``
(T the period between acquisitions), within 4 standard errors of its sample estimate over the
runs; the magnetometer's disturbance ``D(d)^2 = (D_0 exp(-d / L))^2`` added to the variance at
a wall distance ``d``; the white draws are those of the sensor without a drift (their own
stream).
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.sensors import acquisition as smodels
from urbannav.sensors import delay_line, stage
from urbannav.sensors import noise as snoise
from urbannav.sensors.noise_params import noise_params
from urbannav.sensors.suite import SensorConfig, build_suite

ROOT = Path(__file__).resolve().parents[2]
DT = 0.01
RUNS = 4000
STEPS = 400
X = jnp.asarray([0.0, 0.0, 50.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])


def _errors(inst, env, steps=STEPS, runs=RUNS):
    """``(runs, acquisitions)`` of ``z - h`` from the engine's stage over ``steps`` steps."""
    sch = inst.schedule
    npar = noise_params(inst, jnp.float64)
    fpar = noise_params(inst, jnp.float64, filter=True)
    h = float(inst.meas_model().predict(X)[0])
    period_s = sch.period_steps * DT

    def one(run_key):
        sk = snoise.sensor_key(run_key, inst.name)
        st0 = smodels.init_state(inst, snoise.state_key(sk), jnp.float64, npar)
        line0 = delay_line.empty(sch, inst.m, jnp.float64)

        def body(c, k):
            line, st = c
            line, arr, _, st = stage.sense(inst, sch, line, k, sk, X, env, jnp.float64, npar,
                                           fpar, state=st, period_s=period_s)  # fmt: skip
            return (line, st), (arr.z[0] - h, arr.valid)

        _, (e, v) = jax.lax.scan(body, (line0, st0), jnp.arange(1, steps + 1))
        return e, v

    keys = jax.random.split(jax.random.PRNGKey(5), runs)
    e, v = jax.jit(jax.vmap(one))(keys)
    e, v = np.asarray(e), np.asarray(v)
    assert np.all(v == v[0]) and v[0].sum() == steps // sch.period_steps
    return e[:, v[0]]


def _check_autocov(e, lags, expected, start=0):
    """Sample covariance of the errors at acquisitions ``start`` and ``start + lag``."""
    n = e.shape[0]
    for lag, c_exp in zip(lags, expected, strict=True):
        a, b = e[:, start], e[:, start + lag]
        c = float(np.mean((a - a.mean()) * (b - b.mean())))
        # standard error of a sample covariance of two jointly normal variables
        se = math.sqrt((a.var() * b.var() + c * c) / n)
        assert abs(c - c_exp) < 4 * se, (lag, c, c_exp, se)


def test_baro_error_autocovariance():
    cfg = SensorConfig(name="baro", type="baro", turn_on_sigma_m=1.5, bias_sigma_m=2.0,
                       bias_tau_s=0.5, noise={"h": 0.4})  # fmt: skip
    (inst,) = build_suite([cfg], DT)
    assert smodels.has_state(inst) and inst.schedule.period_steps == 5  # 20 Hz
    e = _errors(inst, smodels.make_env(1, 1))
    T = 0.05
    lags = [0, 1, 10, 39]
    exp = [1.5**2 + 2.0**2 * math.exp(-n * T / 0.5) + (0.4**2 if n == 0 else 0.0) for n in lags]
    _check_autocov(e, lags, exp)
    # stationary: the same law 40 acquisitions (4 correlation times) on
    _check_autocov(e, lags, exp, start=40)
    assert abs(e.mean()) < 4 * math.sqrt(exp[0] / e.size) * 10  # zero mean (correlated samples)


def test_the_drift_changes_no_white_draw():
    """The white noise of a drifting sensor is the draw of the same sensor without the drift
    (the state has a stream of its own): with the drift set to zero the errors are white."""
    cfg = SensorConfig(name="baro", type="baro", turn_on_sigma_m=0.0, bias_sigma_m=0.0,
                       noise={"h": 0.4})  # fmt: skip
    (inst,) = build_suite([cfg], DT)
    e = _errors(inst, smodels.make_env(1, 1), steps=50, runs=8)
    env = smodels.make_env(1, 1)
    for r, run_key in enumerate(jax.random.split(jax.random.PRNGKey(5), 8)):
        sk = snoise.sensor_key(run_key, inst.name)
        k = 5  # the first acquisition
        m = smodels.measure(inst, X, env, snoise.acquisition_key(sk, k))
        assert float(m.z[0] - X[2]) == e[r, 0]


def test_magnetometer_disturbance_grows_near_a_wall():
    base = dict(hard_iron_deg=1.0, bias_sigma_deg=1.0, bias_tau_s=100.0, disturbance_deg=6.0,
                disturbance_range_m=4.0, disturbance_tau_s=0.2, noise={"psi_deg": 0.5})  # fmt: skip
    (inst,) = build_suite([SensorConfig(name="mag", type="magnetometer", **base)], DT)
    deg = math.pi / 180.0
    for wall in (0.0, 3.0, math.inf):
        env = smodels.make_env(3, 1, wall, 50.0)
        e = _errors(inst, env, steps=20, runs=RUNS)
        d = 6.0 * math.exp(-wall / 4.0)
        var = (1.0 + 1.0 + d * d + 0.25) * deg * deg
        _check_autocov(e, [0], [var])


def test_baro_in_the_closed_loop_is_inconsistent_until_the_filter_covers_its_drift(runners):
    """Test 1 with a barometer: fused with its white sigma only, the filter follows the baro's
    offset and drift with a sigma of decimetres (measured, 16 runs: h RMS 1.71 m against a
    1-sigma of 0.19 m, NEES 342); with the filter's sigma set to the error's whole 1-sigma it
    is consistent again (0.48 m against 0.28 m, NEES 11.1 in a band of about 9-15). One
    compiled program for both (the filter's sigma is traced)."""
    from urbannav.config import load_scenario
    from urbannav.sweeps.point import run_study

    path = ROOT / "scenarios" / "paper" / "test1.toml"
    base = ["montecarlo.duration_s=4", "montecarlo.runs=8", "output.record_every_steps=50",
            "sensors.baro.type=baro"]  # fmt: skip
    total = math.sqrt(0.3**2 + 2.0**2 + 1.0**2)  # white, turn-on, drift (the defaults)
    out = {}
    for name, sets in (
        ("white", base),
        ("covered", [*base, f"sensors.baro.filter_noise.h={total}"]),
    ):
        ds = run_study(load_scenario(path, sets), cache=runners)
        late = ds.time.values >= 2.0
        e = ds.estimate.values[:, late, 2] - ds.truth.values[:, late, 2]
        sd = ds["std"].values[:, late, 2]
        hi = ds.attrs["nees_band_95"][1]
        out[name] = (float(np.sqrt(np.mean(e**2))), float(np.mean(sd)),
                     float(np.mean(ds.nees_mean.values[late])), float(hi))  # fmt: skip
    rms, sd, nees, hi = out["white"]
    assert rms > 3 * sd and nees > 5 * hi, out
    rms, sd, nees, hi = out["covered"]
    assert rms < 3 * sd and nees < 2 * hi, out
