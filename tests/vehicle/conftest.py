"""Shared fixtures for the vehicle tests: the default aircraft, its level trim, a closed loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.vehicle import dynamics, guidance, integrate, params, trim


@pytest.fixture(scope="session")
def ac():
    return params.aircraft()


@pytest.fixture(scope="session")
def level(ac):
    return trim.trim(ac, 30.0, 0.0, 50.0)


def _closed_loop(ac, plan, x0, dt):
    """Nonlinear model, RK4, perfect state feedback u_k = control(plan_k, x_k).

    Returns states (n + 1, 12) (x_0 ... x_n) and inputs (n, 4)."""
    cmd = guidance.GuidancePlan(*(jnp.asarray(a) for a in plan))

    def step(x, k):
        u = guidance.control(cmd.x_cmd[k], cmd.u_ff[k], cmd.K[k], x, ac)
        xn = integrate.rk4_step(dynamics.derivatives, x, u, dt, ac)
        return xn, (xn, u)

    run = jax.jit(lambda x: jax.lax.scan(step, x, jnp.arange(cmd.x_cmd.shape[0])))
    _, (xs, us) = run(jnp.asarray(x0))
    xs = np.concatenate([np.asarray(x0)[None], np.asarray(xs)], axis=0)
    return xs, np.asarray(us)


@pytest.fixture(scope="session")
def closed_loop(ac):
    def f(plan, x0, dt):
        return _closed_loop(ac, plan, x0, dt)

    return f
