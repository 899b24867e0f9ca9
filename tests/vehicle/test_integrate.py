"""RK4: fourth-order convergence on the nonlinear aircraft, batches through vmap."""

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.vehicle import dynamics, integrate


def _run(ac, x0, u, dt, t_end):
    n = int(round(t_end / dt))
    step = jax.jit(lambda x: integrate.rk4_step(dynamics.derivatives, x, u, dt, ac))

    def body(x, _):
        return step(x), None

    x, _ = jax.lax.scan(body, x0, None, length=n)
    return np.asarray(x)


def test_rk4_fourth_order(ac, level):
    # perturbed trim: phugoid, short period and Dutch roll all excited
    x0 = jnp.asarray(
        level.x + np.array([0, 0, 0, 2.0, 0.05, 0.03, 0.1, -0.05, 0.1, 0.2, 0.1, -0.1])
    )
    u = jnp.asarray(level.u + np.array([0.02, -0.03, 0.01, 5.0]))
    t_end = 2.0
    ref = _run(ac, x0, u, 0.01 / 32, t_end)
    dts = [0.02, 0.01, 0.005]
    errs = [np.max(np.abs(_run(ac, x0, u, dt, t_end) - ref)) for dt in dts]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.6) and np.all(orders < 4.6), (errs, orders)


def test_rk4_on_batches(ac, level):
    rng = np.random.default_rng(1)
    xs = level.x[:, None] + 0.01 * rng.standard_normal((12, 7))
    u = jnp.asarray(level.u)
    f_soa = jax.vmap(dynamics.derivatives, in_axes=(1, None, None), out_axes=1)
    got = integrate.rk4_step(f_soa, jnp.asarray(xs), u, 0.01, ac)
    want = np.stack(
        [
            np.asarray(integrate.rk4_step(dynamics.derivatives, xs[:, i], u, 0.01, ac))
            for i in range(7)
        ],
        axis=1,
    )
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-12)
    # any batch shape through vmap of the step itself
    xb = jnp.asarray(np.moveaxis(xs[:, :6].reshape(12, 2, 3), 0, -1))  # (2, 3, 12)
    step = jax.vmap(jax.vmap(lambda x: integrate.rk4_step(dynamics.derivatives, x, u, 0.01, ac)))
    got2 = np.asarray(step(xb))
    np.testing.assert_allclose(np.moveaxis(got2, -1, 0).reshape(12, 6), want[:, :6], rtol=1e-12)


def test_looped_rk4_equals_unrolled(ac, level):
    """The scan-over-stages RK4 is the same step to rounding, also through jacfwd (Eq. 9)."""
    x0 = jnp.asarray(
        level.x + np.array([0, 0, 0, 1.0, 0.02, 0.01, 0.1, -0.02, 0.1, 0.1, 0.05, -0.1])
    )
    u = jnp.asarray(level.u + np.array([0.01, -0.02, 0.01, 3.0]))

    def a(x):
        return integrate.rk4_step(dynamics.derivatives, x, u, 0.01, ac)

    def b(x):
        return integrate.rk4_step_looped(dynamics.derivatives, x, u, 0.01, ac)

    np.testing.assert_allclose(np.asarray(b(x0)), np.asarray(a(x0)), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(jax.jacfwd(b)(x0)), np.asarray(jax.jacfwd(a)(x0)), rtol=1e-11, atol=1e-12
    )
