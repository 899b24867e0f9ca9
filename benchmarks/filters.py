"""ENKF throughput on the 12-state fixed-wing RK4 model versus FilterPy and Stone Soup.

Forecast (RK4, dt = 0.01 s, process noise Q = 1e-4 I) + analysis with the paper's AHRS (every
step: phi, theta, psi, p, q, r) and ADS (every 2nd step: h, V_T, alpha, beta), Table 4 sigmas,
N = 1000 members. Ours: ``urbannav.sim.fusion`` (ENKF, ``variant="paper"``) in a
``lax.scan``, ``vmap`` over Monte Carlo runs. Peers in the same process on the same model:
FilterPy's ``EnsembleKalmanFilter`` (its predict calls ``fx`` once per member) and Stone Soup's
``EnsemblePredictor`` + ``EnsembleUpdater`` (its transition function gets the whole ensemble).
The peers' model is the same equations (``dynamics.derivatives_numpy``, tested equal to the JAX
model) evaluated by NumPy, as their users would write it: per member for FilterPy, on the
(12, M) ensemble for Stone Soup. ``--peer-model jax`` gives them our jitted JAX step instead
(faster for FilterPy's per-member calls); ``both`` (default) reports both, the headline keys
with NumPy. Figures are particle-steps per second = members x runs x steps / s,
medians over repetitions.

    python benchmarks/filters.py [--json] [--runs 20] [--steps 200] [--reps 5] [--dtype float32]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.sim.fusion import FusedSensor, make_filter
from urbannav.vehicle import dynamics, integrate, params, trim

DT = 0.01
M = 1000
DEG = np.pi / 180
AHRS_IDX = (6, 7, 8, 9, 10, 11)
ADS_IDX = (2, 3, 4, 5)
AHRS_SIG = np.array([2.71, 1.65, 8.27, 0.6, 0.6, 0.6]) * DEG
ADS_SIG = np.array([1.5, 1.0, 1.0 * DEG, 1.0 * DEG])


def _model(dtype):
    p = params.aircraft()
    tr = trim.trim(p, 30.0, alt_m=125.0)
    x0 = np.array(tr.x, float)
    x0[0] = 5.0
    P0 = np.diag([1.0, 1.0, 1.0, 0.25] + [DEG**2] * 8)

    def step_fn(x, u):
        return integrate.rk4_step(dynamics.derivatives, x, u, DT, p)

    return step_fn, jnp.asarray(x0, dtype), jnp.asarray(P0, dtype), jnp.asarray(tr.u, dtype), x0, P0


def bench_ours(runs, steps, reps, dtype):
    step_fn, x0, P0, u, _, _ = _model(dtype)
    sensors = (FusedSensor("ahrs", AHRS_IDX, 1, 0, 0), FusedSensor("ads", ADS_IDX, 2, 0, 0))
    Qd = jnp.full((12,), 1e-4, dtype)  # diagonal Q = 1e-4 I_12 (Sec. IV.C)
    filt = make_filter("enkf", step_fn=step_fn, Q=Qd, sensors=sensors, particles=M, variant="paper")
    z_ahrs = x0[jnp.array(AHRS_IDX)]
    z_ads = x0[jnp.array(ADS_IDX)]
    arr = ((z_ahrs, jnp.asarray(AHRS_SIG, dtype), True), (z_ads, jnp.asarray(ADS_SIG, dtype), True))

    def run(key):
        k0, k1 = jax.random.split(key)
        fs = filt.init(k0, x0, P0)

        def body(fs, k):
            fs, info = filt.step(fs, u, k, arr, jax.random.fold_in(k1, k))
            return fs, None

        fs, _ = jax.lax.scan(body, fs, jnp.arange(1, steps + 1, dtype=jnp.int32))
        return filt.mean(fs)

    f = jax.jit(jax.vmap(run))
    keys = jax.random.split(jax.random.key(0), runs)
    out = f(keys).block_until_ready()
    assert np.all(np.isfinite(np.asarray(out)))
    times = []
    for r in range(reps):
        keys = jax.random.split(jax.random.key(r + 1), runs)
        t0 = time.perf_counter()
        f(keys).block_until_ready()
        times.append(time.perf_counter() - t0)
    return M * runs * steps / statistics.median(times), times


def _numpy_step(u):
    """The same RK4 step of the same equations, evaluated by NumPy (float64)."""
    p = params.aircraft()
    u = np.asarray(u, float)
    return lambda x: integrate.rk4_step(dynamics.derivatives_numpy, x, u, DT, p)


def bench_filterpy(steps, model="numpy"):
    from filterpy.kalman import EnsembleKalmanFilter

    step_fn, _, _, u, x0, P0 = _model(jnp.result_type(float))
    one = jax.jit(lambda x: step_fn(x, u)) if model == "jax" else _numpy_step(u)

    def fx(x, dt):
        return np.asarray(one(x))

    ahrs = np.array(AHRS_IDX)
    ads = np.array(ADS_IDX)
    enk = EnsembleKalmanFilter(x=x0.copy(), P=P0, dim_z=6, dt=DT, N=M, hx=lambda x: x[ahrs], fx=fx)
    enk.Q = 1e-4 * np.eye(12)
    fx(x0, DT)  # compile
    times = []
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        enk.predict()
        enk.hx, enk.dim_z, enk._mean_z = (lambda x: x[ahrs]), 6, np.zeros(6)
        enk.update(x0[ahrs], R=np.diag(AHRS_SIG**2))
        if k % 2 == 0:
            enk.hx, enk.dim_z, enk._mean_z = (lambda x: x[ads]), 4, np.zeros(4)
            enk.update(x0[ads], R=np.diag(ADS_SIG**2))
        times.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(enk.x))
    # median over pairs of steps (one with ADS, one without)
    pair = [times[i] + times[i + 1] for i in range(0, len(times) - 1, 2)]
    return 2 * M / statistics.median(pair), times


def bench_stonesoup(steps, model="numpy"):
    from stonesoup.models.base import GaussianModel
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.base import TransitionModel
    from stonesoup.predictor.ensemble import EnsemblePredictor
    from stonesoup.types.array import CovarianceMatrix, StateVector, StateVectors
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import EnsembleState
    from stonesoup.updater.ensemble import EnsembleUpdater

    step_fn, _, _, u, x0, P0 = _model(jnp.result_type(float))
    if model == "jax":
        batch = jax.jit(jax.vmap(lambda x: step_fn(x, u), in_axes=1, out_axes=1))
    else:
        batch = _numpy_step(u)  # component-wise code: (12, M) rows are batches
    rng = np.random.default_rng(0)
    Q = 1e-4 * np.eye(12)

    class FixedWingRK4(GaussianModel, TransitionModel):
        """Same RK4 fixed-wing model; the whole ensemble (12, M) at once."""

        @property
        def ndim_state(self):
            return 12

        def covar(self, **kwargs):
            return CovarianceMatrix(Q)

        def function(self, state, noise=False, **kwargs):
            sv = np.asarray(state.state_vector, float)
            out = np.asarray(batch(sv))
            if noise:
                out = out + np.linalg.cholesky(Q) @ rng.standard_normal(out.shape)
            return StateVectors(out)

    predictor = EnsemblePredictor(FixedWingRK4())
    updater_ahrs = EnsembleUpdater(
        LinearGaussian(ndim_state=12, mapping=AHRS_IDX, noise_covar=np.diag(AHRS_SIG**2))
    )
    updater_ads = EnsembleUpdater(
        LinearGaussian(ndim_state=12, mapping=ADS_IDX, noise_covar=np.diag(ADS_SIG**2))
    )
    t = datetime.datetime(2016, 1, 1)
    state = EnsembleState.from_gaussian_state(
        __import__("stonesoup.types.state", fromlist=["GaussianState"]).GaussianState(
            StateVector(x0), CovarianceMatrix(P0), timestamp=t
        ),
        M,
    )
    batch(np.asarray(state.state_vector, float))  # compile
    times = []
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        t = t + datetime.timedelta(seconds=DT)
        pred = predictor.predict(state, timestamp=t)
        det = Detection(
            StateVector(x0[list(AHRS_IDX)]),
            timestamp=t,
            measurement_model=updater_ahrs.measurement_model,
        )
        state = updater_ahrs.update(SingleHypothesis(pred, det))
        if k % 2 == 0:
            det = Detection(
                StateVector(x0[list(ADS_IDX)]),
                timestamp=t,
                measurement_model=updater_ads.measurement_model,
            )
            state = updater_ads.update(SingleHypothesis(state, det))
        times.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(state.state_vector, float)))
    pair = [times[i] + times[i + 1] for i in range(0, len(times) - 1, 2)]
    return 2 * M / statistics.median(pair), times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    ap.add_argument("--peer-steps", type=int, default=6, help="steps for FilterPy (slow)")
    ap.add_argument("--stonesoup-steps", type=int, default=40)
    ap.add_argument(
        "--peer-model",
        choices=("numpy", "jax", "both"),
        default="both",
        help="how the peers evaluate the model: NumPy (as their users would), our jitted JAX "
        "step, or both (the headline keys use NumPy)",
    )
    a = ap.parse_args(argv)
    if a.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float32 if a.dtype == "float32" else jnp.float64
    ours, t_ours = bench_ours(a.runs, a.steps, a.reps, dtype)
    ours1, _ = bench_ours(1, a.steps, a.reps, dtype)
    head = "jax" if a.peer_model == "jax" else "numpy"
    fp, _ = bench_filterpy(a.peer_steps, head)
    ss, _ = bench_stonesoup(a.stonesoup_steps, head)
    extra = {}
    if a.peer_model == "both":
        fpj, _ = bench_filterpy(a.peer_steps, "jax")
        ssj, _ = bench_stonesoup(a.stonesoup_steps, "jax")
        extra = {
            "filterpy_jax_model_particle_steps_per_s": fpj,
            "stonesoup_jax_model_particle_steps_per_s": ssj,
            "ratio_filterpy_jax_model": ours / fpj,
            "ratio_stonesoup_jax_model": ours / ssj,
        }
    res = {
        "ours_particle_steps_per_s": ours,
        "filterpy_particle_steps_per_s": fp,
        "stonesoup_particle_steps_per_s": ss,
        "ratio": ours / fp,
        "ratio_stonesoup": ours / ss,
        "device": str(
            jax.devices()[0].device_kind
            if hasattr(jax.devices()[0], "device_kind")
            else jax.devices()[0]
        ),
        "platform": jax.default_backend(),
        "dtype": a.dtype,
        "peers_model": head,
        "peers_model_dtype": "float64" if head == "numpy" else str(jnp.result_type(float)),
        **extra,
        "members": M,
        "runs": a.runs,
        "steps": a.steps,
        "ours_single_run_particle_steps_per_s": ours1,
        "ours_times_s": t_ours,
        "variant": "paper",
        "machine": f"{platform.machine()} {os.cpu_count()} cpus",
        "jax": jax.__version__,
    }
    if a.json:
        print(json.dumps(res))
    else:
        print(
            f"device {res['device']} ({res['platform']}), ours {a.dtype}, N = {M}, runs = {a.runs}"
        )
        print(f"ours (vmap over {a.runs} runs): {ours:.3g} particle-steps/s")
        print(f"ours (1 run):                {ours1:.3g} particle-steps/s")
        print(f"FilterPy EnsembleKalmanFilter: {fp:.3g} particle-steps/s  (ratio {ours / fp:.0f}x)")
        print(f"Stone Soup Ensemble*:          {ss:.3g} particle-steps/s  (ratio {ours / ss:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
