"""Equations of motion: batching, dtype, symmetry, closed-form physics checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.states import ALPHA, PSI, THETA, XN, H
from urbannav.vehicle import dynamics, integrate


def _simulate(ac, x0, u, dt, n):
    u = jnp.asarray(u)

    def body(x, _):
        xn = integrate.rk4_step(dynamics.derivatives, x, u, dt, ac)
        return xn, xn

    _, xs = jax.jit(lambda x: jax.lax.scan(body, x, None, length=n))(jnp.asarray(x0))
    return np.concatenate([np.asarray(x0)[None], np.asarray(xs)])


def test_vmap_struct_of_arrays_and_dtype(ac, level):
    rng = np.random.default_rng(0)
    X = level.x[:, None] + 0.05 * rng.standard_normal((12, 5))
    f = jax.vmap(dynamics.derivatives, in_axes=(1, None, None), out_axes=1)
    got = np.asarray(f(jnp.asarray(X), jnp.asarray(level.u), ac))
    for i in range(5):
        np.testing.assert_allclose(
            got[:, i], np.asarray(dynamics.derivatives(X[:, i], level.u, ac)), rtol=1e-13
        )
    x32 = dynamics.derivatives(jnp.asarray(level.x, jnp.float32), level.u, ac)
    assert x32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(x32)[0], 30.0, rtol=1e-5)
    g32 = f(jnp.asarray(X, jnp.float32), jnp.asarray(level.u, jnp.float32), ac)
    assert g32.dtype == jnp.float32
    # float32 rounds at eps32 = 1.2e-7 relative per operation: the derivatives agree with the
    # float64 ones to a few eps32 of each component's magnitude over the batch (measured: at most
    # 4.4 eps32, 2.4e-6 absolute); 16 eps32 leaves a factor ~4 and fails at 1e-5 relative.
    scale = np.abs(got).max(axis=1, keepdims=True)
    err = np.abs(np.asarray(g32, dtype=float) - got)
    assert np.all(err <= 16 * np.finfo(np.float32).eps * scale), (err / scale).max()
    assert err.max() > 0  # really float32, not float64 under another name


def test_mirror_symmetry(ac, level):
    """Negating beta, phi, psi, p, r, x_E (and delta_a, delta_r) mirrors the trajectory."""
    mirror = np.ones(12)
    mirror[[1, 5, 6, 8, 9, 11]] = -1.0
    umirror = np.array([-1.0, 1.0, -1.0, 1.0])
    x0 = level.x + np.array([0, 1.5, 0.5, 1.0, 0.02, 0.03, 0.2, 0.01, 0.1, 0.1, 0.05, -0.08])
    u = level.u + np.array([0.03, -0.01, -0.02, 3.0])
    a = _simulate(ac, x0, u, 0.01, 500)
    b = _simulate(ac, mirror * x0, umirror * u, 0.01, 500)
    assert np.max(np.abs(a[:, 6])) > 0.1  # the lateral motion is not trivial
    np.testing.assert_allclose(b, a * mirror, rtol=1e-10, atol=1e-9)


def test_power_off_glide_ratio(ac, level):
    """F_T = 0, elevator at level trim: the glide settles at gamma = -atan(CD/CL) (closed form)."""
    u = level.u.copy()
    u[3] = 0.0
    dt, n = 0.02, 20000  # 400 s: the phugoid (lightly damped) dies out
    xs = _simulate(ac, level.x, u, dt, n)
    late = xs[n // 2 :]
    glide = (late[-1, XN] - late[0, XN]) / (late[0, H] - late[-1, H])
    # steady glide: alpha is set by the pitch balance (the same as at level trim)
    a = late[-1, ALPHA]
    de = u[1]
    cl = ac.CL0 + ac.CL_alpha * a + ac.CL_delta_e * de
    cd = ac.CD0 + ac.CD_alpha * a + ac.CD_delta_e * de
    assert a == pytest.approx(level.x[ALPHA], abs=2e-3)
    assert glide == pytest.approx(cl / cd, rel=0.02)
    assert 8.0 < glide < 25.0  # a small UAS glides at L/D ~ 10-20
    assert late[-1, THETA] - late[-1, ALPHA] == pytest.approx(-np.arctan(cd / cl), abs=2e-3)


def test_vacuum_ballistic(ac):
    """rho = 0, F_T = 0: a parabola, V from the components, no rotation."""
    vac = ac._replace(rho_kgm3=0.0)
    g0 = 0.2
    x0 = np.zeros(12)
    x0[[2, 3, 4, 7]] = [100.0, 30.0, 0.05, 0.05 + g0]
    t = 3.0
    xs = _simulate(vac, x0, np.zeros(4), 0.01, 300)
    vn, vu = 30 * np.cos(g0), 30 * np.sin(g0)
    assert xs[-1, XN] == pytest.approx(vn * t, abs=1e-7)
    assert xs[-1, H] == pytest.approx(100 + vu * t - 0.5 * ac.g_mps2 * t * t, abs=1e-7)
    assert xs[-1, 3] == pytest.approx(np.hypot(vn, vu - ac.g_mps2 * t), abs=1e-7)
    assert xs[-1, THETA] == pytest.approx(x0[THETA], abs=1e-12)


def _dcm(phi, theta, psi):
    cf, sf, ct, st, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(theta),
        np.sin(theta),
        np.cos(psi),
        np.sin(psi),
    )
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def test_torque_free_angular_momentum(ac):
    """rho = 0: inertial angular momentum R J w and rotational energy are conserved."""
    vac = ac._replace(rho_kgm3=0.0)
    J = np.array([[ac.Jx_kgm2, 0, -ac.Jxz_kgm2], [0, ac.Jy_kgm2, 0], [-ac.Jxz_kgm2, 0, ac.Jz_kgm2]])
    x0 = np.zeros(12)
    x0[[3, 6, 7, 8, 9, 10, 11]] = [30.0, 0.1, 0.2, -0.3, 0.5, -0.3, 0.4]
    xs = _simulate(vac, x0, np.zeros(4), 0.002, 1000)

    def mom(x):
        w = x[9:12]
        return _dcm(x[6], x[7], x[8]) @ (J @ w), 0.5 * w @ J @ w

    h0, e0 = mom(xs[0])
    h1, e1 = mom(xs[-1])
    assert np.linalg.norm(xs[-1, 9:] - xs[0, 9:]) > 0.05  # the rates do change
    np.testing.assert_allclose(h1, h0, atol=1e-9)
    assert e1 == pytest.approx(e0, rel=1e-10)


def test_stall_blend_matches_beard_mclain(ac):
    a = np.linspace(-0.9, 0.9, 181)
    m, a0 = ac.M_stall, ac.alpha0_rad
    sig = (1 + np.exp(-m * (a - a0)) + np.exp(m * (a + a0))) / (
        (1 + np.exp(-m * (a - a0))) * (1 + np.exp(m * (a + a0)))
    )
    want = (1 - sig) * (ac.CL0 + ac.CL_alpha * a) + sig * 2 * np.sign(a) * np.sin(a) ** 2 * np.cos(
        a
    )
    got = np.asarray(dynamics.lift_coefficient(jnp.asarray(a), ac))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    # float32 does not overflow deep past stall
    big = dynamics.lift_coefficient(jnp.asarray([1.4, -1.4, 3.0], jnp.float32), ac)
    assert np.all(np.isfinite(np.asarray(big)))


def test_steady_wind_shifts_ground_track_only(ac, level):
    x = level.x.copy()
    x[[6, 8]] = [0.2, 0.7]
    wind = np.array([3.0, -4.0, 0.5])
    f0 = np.asarray(dynamics.derivatives(x, level.u, ac))
    f1 = np.asarray(dynamics.derivatives(x, level.u, ac, jnp.asarray(wind)))
    np.testing.assert_allclose(f1[3:], f0[3:], rtol=0, atol=0)
    np.testing.assert_allclose(f1[:3] - f0[:3], [3.0, -4.0, -0.5], atol=1e-12)


def test_position_rates_match_dcm(ac, level):
    x = level.x.copy()
    x[[5, 6, 7, PSI]] = [0.05, 0.3, -0.2, 2.0]
    f = np.asarray(dynamics.derivatives(x, level.u, ac))
    V, a, b = x[3], x[4], x[5]
    vb = V * np.array([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
    ned = _dcm(x[6], x[7], x[8]) @ vb
    np.testing.assert_allclose(f[:3], [ned[0], ned[1], -ned[2]], rtol=1e-12)


def test_saturate(ac):
    u = jnp.asarray([[1.0, -1.0, 0.1, 500.0], [-1.0, 0.2, -2.0, -500.0]])
    s = np.asarray(dynamics.saturate(u, ac))
    np.testing.assert_allclose(
        s,
        [
            [ac.delta_a_max_rad, -ac.delta_e_max_rad, 0.1, ac.thrust_max_n],
            [-ac.delta_a_max_rad, 0.2, -ac.delta_r_max_rad, ac.thrust_min_n],
        ],
    )


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_sincos_matches_numpy_to_an_ulp(dtype):
    x = np.concatenate(
        [
            np.linspace(-10.0, 10.0, 20001),
            np.random.default_rng(0).uniform(-1e3, 1e3, 20000),
            [0.0, -0.0, np.pi / 2, -np.pi, 1e-30, 1e3 * np.pi],
        ]
    ).astype(dtype)
    s, c = dynamics.sincos(jnp.asarray(x))
    assert s.dtype == c.dtype == dtype
    eps = np.finfo(dtype).eps
    x64 = x.astype(np.float64)
    np.testing.assert_allclose(np.asarray(s, np.float64), np.sin(x64), rtol=0, atol=eps)
    np.testing.assert_allclose(np.asarray(c, np.float64), np.cos(x64), rtol=0, atol=eps)
    assert np.asarray(s)[np.nonzero(x == 1e-30)[0][0]] == dtype(1e-30)
    s_bad, c_bad = dynamics.sincos(jnp.asarray([np.nan, np.inf, -np.inf], dtype))
    assert np.all(np.isnan(np.asarray(s_bad))) and np.all(np.isnan(np.asarray(c_bad)))


def test_numpy_evaluation_is_the_same_model(ac):
    """derivatives_numpy (the benchmark peers' model) evaluates the same equations."""
    import numpy as np

    from urbannav.vehicle.dynamics import derivatives_numpy

    rng = np.random.default_rng(3)
    base = np.array([5, 0, 75, 30, 0.0893, 0.01, 0.05, 0.0893, 0.02, 0.01, 0.02, -0.01])
    X = base[:, None] + rng.normal(size=(12, 40)) * np.array([1, 1, 1, 2] + [0.05] * 8)[:, None]
    u = np.array([0.01, -0.2, 0.01, 20.0])
    got = derivatives_numpy(X, u, ac)
    want = np.stack([np.asarray(dynamics.derivatives(X[:, i], u, ac)) for i in range(40)], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    wind = np.array([2.0, -1.0, 0.5])
    np.testing.assert_allclose(
        derivatives_numpy(X[:, 0], u, ac, wind),
        np.asarray(dynamics.derivatives(X[:, 0], u, ac, wind)),
        rtol=1e-12,
        atol=1e-12,
    )
