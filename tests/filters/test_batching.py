"""Long-run numerical health and batching over Monte Carlo runs."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filters_testkit import Q_CV

from urbannav.filters import enkf, gaussian, registry
from urbannav.filters.registry import ESTIMATORS
from urbannav.sim.fusion import FusedSensor, make_filter

SENSORS = (
    FusedSensor("vel", (2, 3), 1, 0, 0),
    FusedSensor("pos", (0, 1), 7, 3, 12),  # 2 slots
    FusedSensor("pe", (1,), 5, 0, 0),
)
SIGS = (jnp.array([0.3, 0.3]), jnp.array([0.4, 0.5]), jnp.array([0.2]))
X0 = jnp.array([0.0, 0.0, 1.0, 0.5])
P0 = jnp.diag(jnp.array([1.0, 1.0, 0.3, 0.3]))


def _nonlinear_step(x, u):
    """A mildly nonlinear variant of the constant-velocity model (turning with speed)."""
    w = 0.05 * jnp.tanh(x[2])
    return jnp.stack(
        [
            x[0] + 0.1 * x[2],
            x[1] + 0.1 * x[3],
            x[2] + 0.1 * (u[0] - w * x[3]),
            x[3] + 0.1 * (u[1] + w * x[2]),
        ]
    )


def _synthetic_run(filt, key, n_steps, step_fn=_nonlinear_step):
    """Truth + measurements generated inside the scan; arrivals carry the truth at k - delay
    (kept in a short history buffer)."""
    kf, kx = jax.random.split(key)
    fs = filt.init(kf, X0, P0)
    hist = jnp.zeros((16, 4))

    def body(carry, k):
        x, fs, hist = carry
        kk = jax.random.fold_in(kx, k)
        kw, *km = jax.random.split(kk, 1 + len(SENSORS))
        x = step_fn(x, jnp.zeros(2)) + jnp.sqrt(jnp.diag(Q_CV)) * jax.random.normal(kw, (4,))
        hist = jnp.roll(hist, 1, axis=0).at[0].set(x)
        arr = []
        for s, sig, kz in zip(SENSORS, SIGS, km, strict=True):
            xa = hist[s.delay_steps]
            z = xa[jnp.array(s.idx)] + sig * jax.random.normal(kz, (len(s.idx),))
            arr.append((z, sig, jax.random.uniform(kz) > 0.1))  # 10% dropouts
        fs, info = filt.step(fs, jnp.zeros(2), k, tuple(arr), kk)
        return (x, fs, hist), (info.mean, info.std, info.nis)

    ks = jnp.arange(1, n_steps + 1, dtype=jnp.int32)
    (x, fs, _), out = jax.lax.scan(body, (X0, fs, hist), ks)
    return fs, out


@pytest.mark.parametrize(
    "kind", [k for k in sorted(ESTIMATORS) if not registry.build(k).process_input]
)
def test_jit_vmap_over_100_runs_equals_loop_of_single_runs(kind):
    # every registered estimator; each takes its own keys (the ENKF's here) and ignores others'
    opts = {"particles": 64, "enkf_variant": "exact-r"}
    filt = make_filter(kind, step_fn=_nonlinear_step, Q=Q_CV, sensors=SENSORS, options=opts)
    assert filt.n_slots == 2
    keys = jax.random.split(jax.random.key(42), 100)
    single = jax.jit(lambda k: _synthetic_run(filt, k, 30)[1])
    batched = jax.jit(jax.vmap(lambda k: _synthetic_run(filt, k, 30)[1]))(keys)
    for i in range(100):
        one = single(keys[i])
        for a, b in zip(one, batched, strict=True):
            np.testing.assert_allclose(np.asarray(b[i]), np.asarray(a), rtol=1e-9, atol=1e-11)
    nis = np.asarray(batched[2])
    assert np.isfinite(nis[:, :, 0]).mean() > 0.8  # the every-step sensor was fused most steps
    assert np.isnan(nis[:, :, 2]).mean() > 0.75  # the 1-in-5 sensor mostly not due


def test_covariance_symmetric_psd_over_1e5_steps():
    filt = make_filter("ekf", step_fn=_nonlinear_step, Q=Q_CV, sensors=SENSORS)
    fs = filt.init(jax.random.key(0), X0, P0)

    def chunk(fs, k0):
        def body(fs, k):
            fs, info = filt.step(
                fs,
                jnp.zeros(2),
                k,
                tuple(
                    (jnp.full(len(s.idx), 0.1), g, True) for s, g in zip(SENSORS, SIGS, strict=True)
                ),
                jax.random.key(0),
            )
            return fs, None

        fs, _ = jax.lax.scan(body, fs, k0 + jnp.arange(100, dtype=jnp.int32))
        return fs, (jnp.linalg.eigvalsh(fs.P).min(), jnp.abs(fs.P - fs.P.T).max(), jnp.trace(fs.P))

    fs, (mineig, asym, tr) = jax.jit(
        lambda fs: jax.lax.scan(chunk, fs, 1 + 100 * jnp.arange(1000, dtype=jnp.int32))
    )(fs)
    assert np.all(np.isfinite(np.asarray(tr)))
    assert np.asarray(asym).max() == 0.0
    assert np.asarray(mineig).min() > -1e-12 * np.asarray(tr).max()
    # the current-block covariance stays positive definite and bounded
    assert np.linalg.eigvalsh(np.asarray(fs.P[:4, :4])).min() > 0
    assert np.asarray(tr)[-1] < 10 * np.asarray(tr)[10]


def test_enkf_stays_finite_over_1e5_steps():
    filt = make_filter(
        "enkf", step_fn=_nonlinear_step, Q=Q_CV, sensors=SENSORS, particles=16, variant="paper"
    )
    fs, (mean, std, nis) = jax.jit(lambda k: _synthetic_run(filt, k, 100_000))(jax.random.key(1))
    assert np.all(np.isfinite(np.asarray(mean))) and np.all(np.isfinite(np.asarray(std)))
    P = np.asarray(enkf.full_mean_cov(fs)[1])
    np.testing.assert_allclose(P, P.T, atol=1e-14)
    assert np.linalg.eigvalsh(P).min() > -1e-10


def test_ekf_state_pytree_shapes():
    st = gaussian.init(jnp.zeros(12), jnp.eye(12), n_slots=2)
    assert st.x.shape == (36,) and st.P.shape == (36, 36) and gaussian.n_slots(st) == 2
    X = enkf.init(jax.random.key(0), jnp.zeros(12, jnp.float32), jnp.eye(12), 10, n_slots=1)
    assert X.X.shape == (24, 10) and X.X.dtype == jnp.float32
