"""EKF consistency (NEES) on the fixed-wing model with the paper's open-space sensors (Table 4)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import chi2

from urbannav.sim.fusion import FusedSensor, make_filter
from urbannav.vehicle import dynamics, integrate, params, trim

DT = 0.01
DEG = np.pi / 180
RUNS, STEPS = 50, 2000

GPS_SIG = np.array([3.67, 3.67, 7.2, 0.1])  # Table 5 ALT-1, GPS V_T 0.1 m/s (Table A1, [38])
AHRS_SIG = np.array([2.71 * DEG, 1.65 * DEG, 8.27 * DEG, 0.6 * DEG, 0.6 * DEG, 0.6 * DEG])
ADS_SIG = np.array([1.5, 1.0, 1.0 * DEG, 1.0 * DEG])
SENSORS = (
    FusedSensor("ahrs", (6, 7, 8, 9, 10, 11), 1, 0, 0),
    FusedSensor("ads", (2, 3, 4, 5), 2, 0, 0),
    FusedSensor("gps", (0, 1, 2, 3), 100, 0, 10),
)
SIGS = (AHRS_SIG, ADS_SIG, GPS_SIG)


def _setup():
    p = params.aircraft()
    tr = trim.trim(p, 30.0, alt_m=125.0)
    x0 = np.asarray(tr.x, float).copy()
    x0[0] = 5.0  # Table 8
    P0 = np.diag([1.0, 1.0, 1.0, 0.25] + [DEG**2] * 8)
    Q = 1e-4 * np.eye(12)

    def step_fn(x, u):
        return integrate.rk4_step(dynamics.derivatives, x, u, DT, p)

    return step_fn, jnp.asarray(x0), jnp.asarray(P0), jnp.asarray(Q), jnp.asarray(tr.u)


def _run(key, filt, step_fn, x0, P0, Q, u):
    """Truth with process noise N(0, Q) per step, measurements from Eq. 4, GPS delay line."""
    kf, kx = jax.random.split(key)
    fs = filt.init(kf, x0, P0)
    Lq = jnp.linalg.cholesky(Q)

    def body(carry, k):
        x, fs, gps_buf = carry
        kk = jax.random.fold_in(kx, k)
        kw, ka, kd, kg = jax.random.split(kk, 4)
        x = step_fn(x, u) + Lq @ jax.random.normal(kw, (12,))
        z_ahrs = x[jnp.array(SENSORS[0].idx)] + SIGS[0] * jax.random.normal(ka, (6,))
        z_ads = x[jnp.array(SENSORS[1].idx)] + SIGS[1] * jax.random.normal(kd, (4,))
        z_gps_now = x[jnp.array(SENSORS[2].idx)] + SIGS[2] * jax.random.normal(kg, (4,))
        arr = (
            (z_ahrs, jnp.asarray(SIGS[0]), True),
            (z_ads, jnp.asarray(SIGS[1]), True),
            (gps_buf, jnp.asarray(SIGS[2]), True),  # arrives at k: acquired at k - 10
        )
        fs, info = filt.step(fs, u, k, arr, kk)
        gps_buf = jnp.where(k % 100 == 0, z_gps_now, gps_buf)
        xm, P = fs.x[:12], fs.P[:12, :12]
        e = x - xm
        nees = e @ jnp.linalg.solve(P, e)
        return (x, fs, gps_buf), (nees, info.nis)

    ks = jnp.arange(1, STEPS + 1, dtype=jnp.int32)
    _, out = jax.lax.scan(body, (x0, fs, jnp.zeros(4)), ks)
    return out


def test_ekf_nees_within_95_percent_band_open_space():
    step_fn, x0, P0, Q, u = _setup()
    filt = make_filter("ekf", step_fn=step_fn, Q=Q, sensors=SENSORS, mode="clone")
    assert filt.n_slots == 1
    keys = jax.random.split(jax.random.key(2016), RUNS)
    nees, nis = jax.jit(jax.vmap(lambda k: _run(k, filt, step_fn, x0, P0, Q, u)))(keys)
    nees = np.asarray(nees)
    assert np.all(np.isfinite(nees))
    mean_nees = nees.mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], RUNS * 12) / RUNS
    inside = (mean_nees > lo) & (mean_nees < hi)
    frac = inside.mean()
    print(f"GPS NIS mean {np.nanmean(np.asarray(nis)[:, :, 2]):.3f}")
    print(
        f"NEES band [{lo:.2f}, {hi:.2f}], fraction of steps inside: {frac:.3f}, mean {mean_nees.mean():.2f}"
    )
    assert frac >= 0.8, frac
    # GPS NIS (4 dof) averaged over arrivals and runs is close to 4 (chi-square mean).
    g = np.asarray(nis)[:, :, 2]
    g = g[np.isfinite(g)]
    # acquisitions at k = 100, ..., 1900 (k = 0 precedes the first filter step: no clone)
    assert g.size == RUNS * (STEPS // 100 - 1)
    assert abs(g.mean() - 4.0) < 4 * np.sqrt(8.0 / g.size) + 0.2
