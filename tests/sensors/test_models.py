"""Measurement models (Eq. 4, Tables 5-6, Eqs. 5-6): Monte Carlo statistics, vision, masks."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.sensors import SensorConfig, build_suite, filter_sigma, make_env, measure
from urbannav.sensors import acquisition as models
from urbannav.sensors.noise_params import noise_params
from urbannav.sensors.suite import build_instance

N_MC = 100_000
X_TRUE = jnp.array(
    [5.0, -2.0, 75.0, 30.0, 0.0893, 0.0003, 0.0003, 0.0893, 0.0005, 0.01, 0.0, -0.02]
)

GPS_H = [[3.67] * 3, [6.96, 6.45, 5.68], [10.25, 9.23, 7.69]]
GPS_V = [[7.2] * 3, [19.59, 17.99, 15.60], [31.98, 28.78, 23.99]]
LTE = [[4.38] * 3, [4.38, 3.48, 4.38], [6.26, 4.38, 6.26]]


def _inst(**kw):
    return build_instance(SensorConfig(**kw), 0.01)


def _sample(inst, env, n=N_MC, seed=0):
    keys = jax.random.split(jax.random.key(seed), n)
    f = jax.jit(jax.vmap(lambda k, e: measure(inst, X_TRUE, e, k), in_axes=(0, None)))
    return f(keys, env)


def _check_cov(z, mean, sigma):
    """Sample mean and covariance of z (n, m) against N(mean, diag(sigma^2)), 5-sigma bounds."""
    n = z.shape[0]
    z = np.asarray(z)
    np.testing.assert_array_less(np.abs(z.mean(0) - mean), 5 * sigma / math.sqrt(n))
    cov = np.atleast_2d(np.cov(z, rowvar=False))
    var_rel = np.diag(cov) / sigma**2 - 1
    np.testing.assert_array_less(np.abs(var_rel), 5 * math.sqrt(2 / n))  # var of s^2: 2 s^4/n
    corr = cov / np.outer(sigma, sigma)
    off = corr[~np.eye(len(sigma), dtype=bool)]
    np.testing.assert_array_less(np.abs(off), 5 / math.sqrt(n))


@pytest.mark.parametrize("alt", [1, 2, 3])
@pytest.mark.parametrize("sl", [1, 2, 3])
def test_gps_covariance_matches_table5(alt, sl):
    inst = _inst(name="gps", type="gps")
    env = make_env(alt, sl)
    m = _sample(inst, env, seed=10 * alt + sl)
    sigma = np.array([GPS_H[alt - 1][sl - 1]] * 2 + [GPS_V[alt - 1][sl - 1], 0.1])
    np.testing.assert_allclose(m.sigma[0], sigma)
    assert bool(m.valid.all())
    _check_cov(m.z, np.asarray(X_TRUE)[[0, 1, 2, 3]], sigma)


@pytest.mark.parametrize("alt", [1, 2, 3])
@pytest.mark.parametrize("sl", [1, 2, 3])
def test_lte_covariance_matches_table6(alt, sl):
    inst = _inst(name="lte", type="lte")
    m = _sample(inst, make_env(alt, sl), seed=100 + 10 * alt + sl)
    sigma = np.array([LTE[alt - 1][sl - 1]] * 2)
    _check_cov(m.z, np.asarray(X_TRUE)[[0, 1]], sigma)


def test_ahrs_covariance_matches_table4():
    inst = _inst(name="ahrs", type="ahrs")
    m = _sample(inst, make_env(2, 1), seed=7)
    deg = math.pi / 180
    sigma = np.array([2.71, 1.65, 8.27, 0.6, 0.6, 0.6]) * deg
    _check_cov(m.z, np.asarray(X_TRUE)[6:], sigma)


def test_mc_check_detects_a_wrong_sigma():
    """The Monte Carlo tolerance is tight enough to catch a 3 % error in sigma."""
    inst = _inst(name="gps", type="gps")
    m = _sample(inst, make_env(3, 1), seed=3)
    sigma = np.array([10.25 * 1.03, 10.25, 31.98, 0.1])
    with pytest.raises(AssertionError):
        _check_cov(m.z, np.asarray(X_TRUE)[:4], sigma)


def hand_sigma_of(L):
    """Eqs. 5-6 by hand with the PX4FLOW numbers: W = L d / f, sigma = s_px FR W / HR."""
    d = 752 * 24e-6  # m, image width on the sensor
    f = 16e-3  # m
    W = L * d / f
    return 4.54 * 6.67 * W / 752


@pytest.mark.parametrize("L", [3.0, 12.5, 40.0])
def test_vision_sigma_eqs_5_6(L):
    left = _inst(name="vl", type="vision", mount="left")
    right = _inst(name="vr", type="vision", mount="right")
    env = make_env(3, 1, wall_left_m=L, wall_right_m=2 * L)
    ml = measure(left, X_TRUE, env, jax.random.key(0))
    mr = measure(right, X_TRUE, env, jax.random.key(0))
    assert bool(ml.valid) and bool(mr.valid)
    np.testing.assert_allclose(ml.sigma, [hand_sigma_of(L)], rtol=1e-12)
    np.testing.assert_allclose(mr.sigma, [hand_sigma_of(2 * L)], rtol=1e-12)
    np.testing.assert_allclose(filter_sigma(left, env), [hand_sigma_of(L)], rtol=1e-12)
    # 12.5 m by hand: 4.54 * 6.67 * 12.5 * 0.0015 = 0.5677...
    if L == 12.5:
        np.testing.assert_allclose(ml.sigma[0], 4.54 * 6.67 * 12.5 * 24e-6 / 16e-3, rtol=1e-12)


def test_vision_noise_statistics():
    inst = _inst(name="vl", type="vision", mount="left")
    m = _sample(inst, make_env(3, 1, wall_left_m=20.0), seed=5)
    _check_cov(m.z, np.asarray(X_TRUE)[[3]], np.array([hand_sigma_of(20.0)]))


def test_no_vision_without_wall_in_range():
    left = _inst(name="vl", type="vision", mount="left", max_range_m=30.0)
    key = jax.random.key(1)
    cases = [
        (make_env(3, 1, wall_left_m=math.inf, wall_right_m=5.0), False),  # wall only on the right
        (make_env(3, 1, wall_left_m=30.5, wall_right_m=5.0), False),  # beyond max range
        (make_env(3, 1, wall_left_m=30.0), True),
        (make_env(1, 1, wall_left_m=math.nan), False),
        (make_env(3, 3, wall_left_m=8.0), True),
    ]
    for env, expect in cases:
        m = measure(left, X_TRUE, env, key)
        assert bool(m.valid) is expect
        assert np.all(np.isfinite(m.z)) and np.all(np.isfinite(m.sigma))


def test_vision_intersection_policy():
    keep = _inst(name="a", type="vision", mount="right")
    drop = _inst(name="b", type="vision", mount="right", in_intersection="drop")
    inter = make_env(2, 2, wall_right_m=10.0)  # sl 2 -> in intersection
    street = make_env(2, 1, wall_right_m=10.0)
    key = jax.random.key(0)
    assert bool(measure(keep, X_TRUE, inter, key).valid)
    assert not bool(measure(drop, X_TRUE, inter, key).valid)
    assert bool(measure(drop, X_TRUE, street, key).valid)
    explicit = make_env(2, 1, wall_right_m=10.0, in_intersection=True)
    assert not bool(measure(drop, X_TRUE, explicit, key).valid)


def test_availability_follows_class_sequence_along_path():
    """A synthetic path's class sequence -> the GPS validity mask of its availability table."""
    avail = [[True, True, True], [True, False, True], [False, False, False]]  # no fix below roofs
    gps = _inst(name="gps", type="gps", availability=avail)
    lte = _inst(name="lte", type="lte")  # default: available everywhere
    rng = np.random.default_rng(0)
    alt = rng.integers(1, 4, size=500)
    sl = rng.integers(1, 4, size=500)
    env = make_env(alt, sl)
    keys = jax.random.split(jax.random.key(2), 500)

    def f(inst):
        return jax.jit(jax.vmap(lambda k, e: measure(inst, X_TRUE, e, k)))(keys, env)

    expect = np.array([avail[a - 1][s - 1] for a, s in zip(alt, sl, strict=True)])
    np.testing.assert_array_equal(np.asarray(f(gps).valid), expect)
    assert bool(f(lte).valid.all())
    # sigma follows the same sequence (Table 5 horizontal) where valid
    sig = np.asarray(f(gps).sigma[:, 0])
    table = np.array([GPS_H[a - 1][s - 1] for a, s in zip(alt, sl, strict=True)])
    np.testing.assert_allclose(sig[expect], table[expect])
    # the paper's sinusoid: classes 1 -> 3 -> 1 as the aircraft climbs out and back in
    alt_path = np.array([3] * 50 + [2] * 20 + [1] * 60 + [2] * 20 + [3] * 50)
    g = _inst(name="g", type="gps", availability="alt1")
    mp = jax.vmap(lambda k, e: measure(g, X_TRUE, e, k))(keys[:200], make_env(alt_path, 1))
    np.testing.assert_array_equal(np.asarray(mp.valid), alt_path == 1)


def test_measure_at_applies_schedule():
    suite = build_suite([SensorConfig(name="gps", type="gps")], 0.01)
    gps = suite["gps"]
    env = make_env(1, 1)
    ks = jnp.arange(300)
    f = jax.jit(jax.vmap(lambda k: models.measure_at(gps, X_TRUE, env, jax.random.key(0), k)))
    assert np.flatnonzero(np.asarray(f(ks).valid)).tolist() == [0, 100, 200]


def test_filter_sigma_default_and_mistuned():
    true = _inst(name="gps", type="gps")
    mis = _inst(
        name="gps", type="gps", filter_noise={"horizontal": 2.0, "V_T": "a1.gps.vt.lopes2012"}
    )
    env = make_env(3, 2)
    np.testing.assert_array_equal(filter_sigma(true, env), [9.23, 9.23, 28.78, 0.1])
    np.testing.assert_array_equal(filter_sigma(mis, env), [2.0, 2.0, 28.78, 0.01])
    # the truth is unchanged by the filter's view
    m = measure(mis, X_TRUE, env, jax.random.key(0))
    np.testing.assert_array_equal(m.sigma, [9.23, 9.23, 28.78, 0.1])
    vis = _inst(name="v", type="vision", mount="left", filter_noise={"pixel_sigma": 2.27})
    e2 = make_env(3, 1, wall_left_m=10.0)
    np.testing.assert_allclose(filter_sigma(vis, e2), [hand_sigma_of(10.0) / 2], rtol=1e-12)
    np.testing.assert_allclose(
        measure(vis, X_TRUE, e2, jax.random.key(0)).sigma, [hand_sigma_of(10.0)], rtol=1e-12
    )


def test_dtype_generic_float32():
    inst = _inst(name="ads", type="ads")
    x32 = X_TRUE.astype(jnp.float32)
    m = jax.jit(lambda x, k: measure(inst, x, make_env(1, 1), k))(x32, jax.random.key(0))
    assert m.z.dtype == jnp.float32 and m.sigma.dtype == jnp.float32
    v = _inst(name="v", type="vision", mount="left")
    env = make_env(1, 1, wall_left_m=jnp.float32(9.0), wall_right_m=jnp.float32(jnp.inf))
    mv = measure(v, x32, env, jax.random.key(0))
    assert mv.z.dtype == jnp.float32
    assert filter_sigma(v, env).dtype == jnp.float32


def test_traced_params_override():
    """NoiseParams are a pytree: a sweep can vmap over sigma tables without recompiling."""
    inst = _inst(name="lte", type="lte")
    p = noise_params(inst)
    scales = jnp.array([1.0, 2.0, 3.0])
    f = jax.vmap(
        lambda s: (
            measure(
                inst,
                X_TRUE,
                make_env(1, 1),
                jax.random.key(0),
                p._replace(sigma_table=p.sigma_table * s),
            ).sigma
        )
    )
    np.testing.assert_allclose(f(scales)[:, 0], 4.38 * scales)
