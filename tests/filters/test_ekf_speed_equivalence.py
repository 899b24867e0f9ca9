"""Issue 16: the restructured EKF computations equal the plain formulas (float64).

* the sequential scalar update (default) against the batch Joseph update with a Cholesky of S
  (Eqs. 10-11): current block, a clone slot (static and traced), a nonlinear ``h``, masking;
* the NIS identity ``sum_j nu_j^2 / s_j = nu^T S^-1 nu``;
* the custom JVP of ``dynamics.sincos`` against (cos, -sin) and central finite differences;
* the EKF's predicted covariance with the aircraft RK4 step against ``F_fd P F_fd^T + Q`` with
  ``F_fd`` from central differences (Eq. 9);
* the whole filter step of the engine (predict + AHRS/ADS/delayed GPS with a clone) with
  sequential and batch updates over 40 steps.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.filters import ekf, gaussian
from urbannav.measurement import MeasModel
from urbannav.sim.fusion import FusedSensor, make_filter
from urbannav.vehicle import dynamics, integrate, params, trim

NX = 5


def _state(seed=0, n_slots=1):
    rng = np.random.default_rng(seed)
    n = NX * (1 + n_slots)
    A = rng.normal(size=(n, n))
    P = A @ A.T / n + 0.1 * np.eye(n)
    x = rng.normal(size=n)
    return gaussian.GaussianState(jnp.asarray(x), jnp.asarray(P), jnp.ones((n_slots,), bool))


@pytest.mark.parametrize("slot", [None, 0, "traced"])
def test_sequential_equals_batch_for_a_selection(slot):
    st = _state(1)
    idx = (0, 2, 3)
    sig = jnp.array([0.3, 0.7, 0.2])
    z = jnp.array([0.4, -1.0, 2.0])

    def go(sequential, s):
        return ekf.update(st, z, idx, sigma=sig, slot=s, sequential=sequential)

    if slot == "traced":
        a, ia = jax.jit(lambda s: go(True, s))(jnp.int32(0))
        b, ib = jax.jit(lambda s: go(False, s))(jnp.int32(0))
    else:
        a, ia = go(True, slot)
        b, ib = go(False, slot)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12, rtol=0)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12, rtol=0)
    np.testing.assert_allclose(ia.innovation, ib.innovation, atol=1e-14, rtol=0)
    np.testing.assert_allclose(ia.nis, ib.nis, rtol=1e-12)
    assert float(jnp.abs(a.x - st.x).max()) > 1e-2  # the update did something
    # the NIS is nu^T S^-1 nu, with S from the prior (independent brute-force NumPy check)
    s0 = 0 if slot is None else NX
    H = np.zeros((3, st.x.shape[0]))
    H[np.arange(3), s0 + np.asarray(idx)] = 1.0
    S = H @ np.asarray(st.P) @ H.T + np.diag(np.asarray(sig) ** 2)
    nu = np.asarray(z) - H @ np.asarray(st.x)
    np.testing.assert_allclose(float(ia.nis), nu @ np.linalg.solve(S, nu), rtol=1e-12)
    K = np.asarray(st.P) @ H.T @ np.linalg.inv(S)
    np.testing.assert_allclose(a.x, np.asarray(st.x) + K @ nu, atol=1e-12)
    np.testing.assert_allclose(a.P, (np.eye(len(st.x)) - K @ H) @ np.asarray(st.P), atol=1e-12)


def test_sequential_equals_batch_for_a_nonlinear_h():
    st = _state(2)
    beacons = jnp.array([[3.0, 1.0], [-2.0, 4.0], [0.5, -3.0]])

    def h(x, aux=None):
        return jnp.sqrt(jnp.sum((x[None, :2] - beacons) ** 2, axis=1))

    model = MeasModel(h=h)
    sig = jnp.array([0.2, 0.5, 0.3])
    z = h(st.x[NX : 2 * NX]) + jnp.array([0.3, -0.4, 0.2])
    a, ia = ekf.update_model(st, model, z, sig, True, 0)
    b, ib = ekf.update_model(st, model, z, sig, True, 0, sequential=False)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12, rtol=0)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12, rtol=0)
    np.testing.assert_allclose(ia.nis, ib.nis, rtol=1e-12)
    assert float(jnp.abs(a.x - st.x).max()) > 1e-2


def test_sequential_invalid_is_identity_and_nan_safe():
    st = _state(3)
    z = jnp.array([jnp.nan, jnp.nan])
    out, info = ekf.update(st, z, (0, 1), sigma=jnp.array([jnp.nan, 0.0]), valid=False, slot=0)
    np.testing.assert_array_equal(out.x, st.x)
    np.testing.assert_array_equal(out.P, st.P)
    assert np.all(np.isnan(info.innovation)) and np.isnan(info.nis)


def test_sincos_jvp_is_the_exact_derivative():
    a = jnp.linspace(-7.0, 7.0, 57)
    (s, c), (ds, dc) = jax.jvp(dynamics.sincos, (a,), (jnp.ones_like(a),))
    np.testing.assert_allclose(ds, np.cos(np.asarray(a)), atol=1e-15)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(a)), atol=1e-15)
    eps = 1e-6
    sp, cp = dynamics.sincos(a + eps)
    sm, cm = dynamics.sincos(a - eps)
    np.testing.assert_allclose(ds, (sp - sm) / (2 * eps), atol=1e-9)
    np.testing.assert_allclose(dc, (cp - cm) / (2 * eps), atol=1e-9)


@pytest.fixture(scope="module")
def aircraft():
    p = params.aircraft()
    tr = trim.trim(p, 30.0, alt_m=125.0)
    x0 = np.array(tr.x, float)
    x0[[5, 6, 9]] = [0.02, 0.05, 0.01]  # off trim: every Jacobian entry in play
    u = jnp.asarray(tr.u, jnp.float64)

    def step(x, uu):
        return integrate.rk4_step_looped(dynamics.derivatives, x, uu, 0.01, p)

    return step, jnp.asarray(x0), u


def test_predict_covariance_matches_finite_difference_jacobian(aircraft):
    step, x0, u = aircraft
    rng = np.random.default_rng(4)
    A = rng.normal(size=(12, 12))
    P0 = A @ A.T / 12 + 0.01 * np.eye(12)
    Q = 1e-4 * np.eye(12)
    out = ekf.predict(gaussian.init(x0, jnp.asarray(P0)), u, step, jnp.asarray(Q))
    eps = 1e-6 * np.maximum(1.0, np.abs(np.asarray(x0)))
    F = np.empty((12, 12))
    for j in range(12):
        e = np.zeros(12)
        e[j] = eps[j]
        F[:, j] = (np.asarray(step(x0 + e, u)) - np.asarray(step(x0 - e, u))) / (2 * eps[j])
    np.testing.assert_allclose(out.P, F @ P0 @ F.T + Q, rtol=1e-6, atol=1e-8)
    np.testing.assert_array_equal(out.x, step(x0, u))


def test_filter_step_sequential_matches_batch_in_the_engine_loop(aircraft):
    step, x0, u = aircraft
    sensors = (
        FusedSensor("ads", (2, 3, 4, 5), 2, 0, 0),
        FusedSensor("ahrs", (6, 7, 8, 9, 10, 11), 1, 0, 0),
        FusedSensor("gps", (0, 1, 2, 3), 10, 0, 3),
    )
    sig = [jnp.array([1.5, 1.0, 0.02, 0.02]), jnp.full((6,), 0.02), jnp.array([2.0, 2.0, 3.0, 0.5])]
    Q = jnp.asarray(1e-4 * np.eye(12))
    P0 = jnp.asarray(np.diag([1.0, 1.0, 1.0, 0.25] + [3e-4] * 8))
    rng = np.random.default_rng(5)
    noise = jnp.asarray(rng.normal(size=(40, 14)))

    def run(sequential):
        filt = make_filter(
            "ekf", step_fn=step, Q=Q, sensors=sensors, draw_initial=False, sequential=sequential
        )

        def body(fs, k):
            xt = x0  # measurements of a fixed truth plus fixed noise
            arr = tuple(
                (xt[jnp.asarray(s.idx)] + sg * noise[k, : len(s.idx)], sg, jnp.asarray(True))
                for s, sg in zip(sensors, sig, strict=True)
            )
            fs, info = filt.step(fs, u, k + 1, arr, jax.random.PRNGKey(0))
            return fs, info.nis

        return jax.lax.scan(body, filt.init(jax.random.PRNGKey(0), x0, P0), jnp.arange(40))

    (a, nis_a), (b, nis_b) = run(True), run(False)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12, rtol=0)
    np.testing.assert_allclose(nis_a, nis_b, rtol=1e-8)
    assert int(np.isfinite(np.asarray(nis_a[:, 2])).sum()) >= 3  # the delayed GPS was fused


def test_estimators_say_their_ensemble_size():
    from urbannav.filters import registry

    assert registry.build("enkf", {"particles": 7}).members == 7
    assert registry.build("ekf").members == 0
    assert registry.build("ukf").members == 0
