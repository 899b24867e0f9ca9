"""ENKF gain localisation (``filter.localization = "position"``, not in the paper): the rows it
masks are not updated, the others are the plain analysis, and it stops the collapse of the
ensemble's spread in a state no sensor measures."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.filters import enkf
from urbannav.sim.fusion import FusedSensor, make_filter
from urbannav.vehicle import dynamics, integrate, params, trim

DEG = np.pi / 180


def test_masked_rows_are_not_updated_and_the_rest_is_the_plain_analysis():
    key = jax.random.key(3)
    P0 = jnp.asarray(np.diag([1.0, 2.0, 0.5, 0.3]) + 0.2)
    st = enkf.init(key, jnp.zeros(4), P0, 400)
    z = jnp.array([0.4, -0.2])
    sig = jnp.array([0.3, 0.5])
    mask = np.array([0.0, 1.0, 1.0, 0.0])
    k = jax.random.key(9)
    plain, _ = enkf.analysis(st, z, (1, 2), sig, True, k)
    loc, _ = enkf.analysis(st, z, (1, 2), sig, True, k, gain_mask=mask)
    np.testing.assert_array_equal(np.asarray(loc.X)[[0, 3]], np.asarray(st.X)[[0, 3]])
    np.testing.assert_allclose(
        np.asarray(loc.X)[[1, 2]], np.asarray(plain.X)[[1, 2]], rtol=0, atol=1e-12
    )
    assert not np.allclose(plain.X[0], st.X[0])  # the plain analysis does move the row
    with pytest.raises(ValueError, match="stochastic"):
        enkf.analysis(st, z, (1, 2), sig, True, None, variant="sqrt", gain_mask=mask)


def _x_e_spread(localize: tuple[int, ...], M: int = 300, steps: int = 100) -> float:
    p = params.aircraft()
    tr = trim.trim(p, 30.0, alt_m=125.0)
    x0 = jnp.asarray(tr.x)
    P0 = jnp.asarray(np.diag([1.0, 1.0, 1.0, 0.25] + [DEG**2] * 8))
    ahrs = (6, 7, 8, 9, 10, 11)
    sig = jnp.asarray(np.array([2.71, 1.65, 8.27, 0.6, 0.6, 0.6]) * DEG)
    f = make_filter(
        "enkf",
        step_fn=lambda x, u: integrate.rk4_step(dynamics.derivatives, x, u, 0.01, p),
        Q=jnp.full((12,), 1e-4),
        sensors=(FusedSensor("ahrs", ahrs, 1, 0, 0),),
        particles=M,
        localize=localize,
    )
    u = jnp.asarray(tr.u)
    arr = ((x0[jnp.array(ahrs)], sig, True),)

    def run(key):
        k0, k1 = jax.random.split(key)
        fs = f.init(k0, x0, P0)

        def body(fs, k):
            fs, info = f.step(fs, u, k, arr, jax.random.fold_in(k1, k))
            return fs, info.std[1]

        return jax.lax.scan(body, fs, jnp.arange(1, steps + 1))[1][-1]

    return float(jnp.mean(jax.jit(jax.vmap(run))(jax.random.split(jax.random.key(0), 4))))


def test_localisation_stops_the_collapse_of_an_unmeasured_state():
    # AHRS only (attitude and rates at 100 Hz): x_E is measured by nothing. Its true spread
    # can only grow (1 m initially, plus process noise and heading errors); the plain ENKF
    # shrinks it through O(1/sqrt(M)) sample correlations with the AHRS states.
    plain = _x_e_spread(())
    loc = _x_e_spread((0, 1))
    assert plain < 0.8, plain
    assert loc > 0.98, loc


def test_localisation_is_for_the_stochastic_enkf():
    kw = dict(step_fn=lambda x, u: x, Q=jnp.eye(2), sensors=(FusedSensor("s", (1,), 1),))
    with pytest.raises(InputError, match="not an option of the EKF"):
        make_filter("ekf", localize=(0,), **kw)
    with pytest.raises(InputError, match="stochastic"):
        make_filter("enkf", localize=(0,), variant="sqrt", **kw)
