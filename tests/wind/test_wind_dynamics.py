"""The aircraft in the air: steady wind open loop, the gust-rate terms, shear and urban values.

Independent truths: a steady uniform wind adds exactly ``w t`` to the ground track (the RK4 of
a constant added rate) and leaves the air-relative states alone; the wind-rate term equals
``-R^T dw/dt`` computed with SciPy's rotations (not the code's own); log-law and urban values
by hand.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from urbannav.vehicle import dynamics, integrate, params, trim
from urbannav.wind import field, ground, steady, urban

DT = 0.01


@pytest.fixture(scope="module")
def ac():
    return params.aircraft()


@pytest.fixture(scope="module")
def level(ac):
    return trim.trim(ac, 30.0, 0.0, 50.0)


def _fly(step, x0, u, n):
    def body(x, _):
        xn = step(x)
        return xn, xn

    _, xs = jax.jit(lambda x: jax.lax.scan(body, x, None, length=n))(jnp.asarray(x0))
    return np.asarray(xs)


def test_steady_wind_open_loop_moves_only_the_ground_track(ac, level):
    """Same inputs (the trim's, open loop), 10 s: ground track = still-air track + w t to
    1e-9 m; V_T, alpha, beta, attitude and rates identical."""
    x0 = jnp.asarray(level.x) + jnp.asarray([0, 0, 0, 0.3, 0.01, 0.002, 0.02, 0, 0.01, 0, 0, 0])
    u = jnp.asarray(level.u)
    w = jnp.asarray([1.5, -5.0, 0.4])
    n = 1000
    still = _fly(lambda x: integrate.rk4_step(dynamics.derivatives, x, u, DT, ac), x0, u, n)
    sample = field.AirSample(w, w, jnp.zeros(3), jnp.zeros(3))
    windy = _fly(lambda x: field.rk4_in_air(x, u, DT, ac, sample), x0, u, n)
    t = DT * np.arange(1, n + 1)
    np.testing.assert_allclose(windy[:, 0] - still[:, 0], 1.5 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(windy[:, 1] - still[:, 1], -5.0 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(windy[:, 2] - still[:, 2], -0.4 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(windy[:, 3:], still[:, 3:], rtol=0, atol=1e-12)
    assert np.ptp(still[:, 6]) > 1e-3  # the flight is not trivial (it rolls)


def test_wind_rate_enters_air_relative_equations_as_minus_RT_wdot(ac, level):
    """d(u_r, v_r, w_r)/dt changes by ``-R^T dw/dt`` (SciPy rotation), the position rates by
    nothing (same wind), the Euler rates by nothing."""
    x = np.asarray(level.x) + np.array([0, 0, 0, 0.5, 0.02, 0.03, 0.3, 0.05, 0.7, 0.1, 0.05, -0.1])
    wd = np.array([0.8, -1.3, 0.6])
    w = np.array([2.0, -3.0, 0.0])
    f0 = np.asarray(dynamics.derivatives(x, level.u, ac, w))
    f1 = np.asarray(dynamics.derivatives(x, level.u, ac, w, wd))

    def uvw(xx, dx):
        V, a, b = xx[3], xx[4], xx[5]
        dV, da, db = dx[3], dx[4], dx[5]
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        du = dV * ca * cb - V * sa * cb * da - V * ca * sb * db
        dv = dV * sb + V * cb * db
        dw = dV * sa * cb + V * ca * cb * da - V * sa * sb * db
        return np.array([du, dv, dw])

    R = Rotation.from_euler("ZYX", [x[8], x[7], x[6]]).as_matrix()  # body -> NED
    np.testing.assert_allclose(uvw(x, f1) - uvw(x, f0), -R.T @ wd, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(
        f1[[0, 1, 2, 6, 7, 8, 9, 10, 11]], f0[[0, 1, 2, 6, 7, 8, 9, 10, 11]]
    )


def test_angular_gusts_act_on_aerodynamic_rates_only(ac, level):
    """With (p_g, q_g, r_g) = (p, -q, -r) the aerodynamic damping sees zero rates (the
    air-relative rates are p - p_g, q + q_g, r + r_g in MIL-F-8785C's convention; the signs
    from first principles in test_gust_rate_signs.py): q_dot equals the rate-free pitching
    moment plus the gyroscopic terms (B&M Eq. 3.13)."""
    x = np.asarray(level.x) + np.array([0, 0, 0, 0, 0, 0, 0, 0, 0, 0.2, 0.1, -0.15])
    g_cancel = x[9:12] * np.array([1.0, -1.0, -1.0])
    f = np.asarray(dynamics.derivatives(x, level.u, ac, None, None, g_cancel))
    x0 = x.copy()
    x0[9:12] = 0
    f_still = np.asarray(dynamics.derivatives(x0, level.u, ac))
    g = dynamics.inertia_constants(ac)
    p, q, r = x[9:12]
    gyro_q = g[4] * p * r - g[5] * (p * p - r * r)
    assert f[10] == pytest.approx(f_still[10] + gyro_q, rel=1e-12, abs=1e-14)
    # Euler kinematics use the inertial rates
    assert f[6] == pytest.approx(p + (q * math.sin(x[6]) + r * math.cos(x[6])) * math.tan(x[7]))


def test_log_law_shear_by_hand():
    """w(h) = w_ref ln(h/z0)/ln(h_ref/z0): z0 = 0.5 m, h_ref = 10 m."""
    assert float(steady.shear_factor(50.0, 10.0, 0.5)) == pytest.approx(
        math.log(100.0) / math.log(20.0), rel=1e-14
    )
    assert math.log(100.0) / math.log(20.0) == pytest.approx(1.537243, rel=1e-6)
    assert float(steady.shear_factor(10.0, 10.0, 0.5)) == pytest.approx(1.0, rel=1e-14)
    assert float(steady.shear_factor(0.2, 10.0, 0.5)) == 0.0  # below z0: no wind
    assert float(steady.shear_factor(75.0, 10.0, None)) == 1.0
    w = np.asarray(steady.steady_ned(75.0, jnp.asarray([0.0, -5.0]), 10.0, 1.0))
    np.testing.assert_allclose(w, [0.0, -5.0 * math.log(75.0) / math.log(10.0), 0.0], rtol=1e-14)
    n, e = steady.vector_from_speed(5.0, 90.0)  # from the east: moves west
    assert (n, e) == pytest.approx((0.0, -5.0), abs=1e-15)
    n, e = steady.vector_from_speed(4.0, 225.0)  # from the south-west: moves north-east
    assert (n, e) == pytest.approx((2 * math.sqrt(2), 2 * math.sqrt(2)), rel=1e-14)


def test_urban_channelling_and_exposure_by_hand():
    """Street north (psi = 0): along = w_N, cross = w_E. Sheltered: (0.8 w_N, 0.2 w_E);
    exposed: unchanged; the exposure lag over s = ell: lambda = lambda* + (1 - lambda*) e^-1."""
    up = urban.UrbanParams(0.8, 0.2, 10.0, urban.DEFAULT_SHELTER)
    w = jnp.asarray([3.0, -5.0])
    np.testing.assert_allclose(np.asarray(urban.apply(w, 0.0, 1.0, up)), [2.4, -1.0], atol=1e-12)
    np.testing.assert_allclose(np.asarray(urban.apply(w, 0.0, 0.0, up)), [3.0, -5.0], atol=1e-12)
    # a street to the east (psi = 90 deg): along = w_E
    got = np.asarray(urban.apply(w, math.pi / 2, 1.0, up))
    np.testing.assert_allclose(got, [0.2 * 3.0, 0.8 * -5.0], atol=1e-12)
    assert float(urban.shelter_target(up, 3, 1, jnp.float64)) == 1.0  # low canyon
    assert float(urban.shelter_target(up, 2, 1, jnp.float64)) == 0.5
    assert float(urban.shelter_target(up, 3, 2, jnp.float64)) == 0.0  # intersection
    assert float(urban.shelter_target(up, 1, 1, jnp.float64)) == 0.0  # above the roofs
    lam = float(urban.relax(1.0, 0.0, 10.0, 10.0))
    assert lam == pytest.approx(math.exp(-1.0), rel=1e-14)


def test_ground_speed_equals_airspeed_in_still_air(level):
    x = np.asarray(level.x) + np.array([0, 0, 0, 0.5, 0.02, 0.03, 0.3, 0.05, 0.7, 0, 0, 0])
    xe = jnp.concatenate([jnp.asarray(x), jnp.zeros(3)])
    assert float(ground.ground_speed(xe)) == pytest.approx(x[3], rel=1e-14)
    R = Rotation.from_euler("ZYX", [x[8], x[7], x[6]]).as_matrix()
    V, a, b = x[3], x[4], x[5]
    v_air = R @ (V * np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)]))
    w = np.array([1.0, -4.0, 0.5])
    xe = jnp.concatenate([jnp.asarray(x), jnp.asarray(w)])
    assert float(ground.ground_speed(xe)) == pytest.approx(np.linalg.norm(v_air + w), rel=1e-13)
