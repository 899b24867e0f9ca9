"""Open sky, the high canyon and Helsinki: availability, DOP and the fix's error statistics."""

import warnings
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city import generate
from urbannav.gnss import receiver, sky_at
from urbannav.gnss import visibility as vis
from urbannav.gnss.frames import DEFAULT_EPOCH

CLOCK_M = 1.0e3


@partial(jax.jit, static_argnames=("n",))
def mc_errors(key, sat, pos, received, el, excess, n, b_m=3.0):
    """n fixes at one point: errors (n, 3) and the reported covariance (4, 4); b_m = 0 gives
    a constant sigma of 3 m."""
    sig = receiver.sigma_el_m(el, 3.0, b_m)

    def one(k):
        rho = receiver.pseudoranges(k, sat, pos, CLOCK_M, sig, excess)
        f = receiver.wls_fix(sat, rho, sig, received)
        return f.pos_m - pos, f.cov

    err, cov = jax.vmap(one)(jax.random.split(key, n))
    return err, cov[0]


@pytest.fixture(scope="module")
def gps():
    c = generate.preset("high-canyon")
    return c, sky_at(c, DEFAULT_EPOCH, constellation="gps+galileo")


def test_open_sky_all_above_mask_received_and_rms_equals_sigma_hdop(gps):
    _, sky = gps
    S = sky.positions(0.0)
    sc = vis.scene_from_city(generate.open_space())
    p = jnp.array([0.0, 0.0, 100.0])
    v = vis.visibility_batch(sc, p[None], S, nlos="reflect")
    above, rec = np.asarray(v.above_mask[0]), np.asarray(v.received[0])
    assert above.sum() >= 8 and np.array_equal(rec, above)
    N = 10_000
    # constant sigma: horizontal RMS = sigma * HDOP
    err, cov = mc_errors(jax.random.PRNGKey(0), S, p, v.received[0], v.el_rad[0],
                         v.excess_m[0], N, b_m=0.0)  # fmt: skip
    err = np.asarray(err)
    rms = np.sqrt(np.mean(np.sum(err[:, :2] ** 2, -1)))
    G = receiver.geometry_matrix(S, p)
    hdop = float(receiver.dop(G, v.received[0]).hdop)
    pred = 3.0 * hdop
    # Monte Carlo sd of the RMS: sd(e_N^2 + e_E^2) / (2 RMS^2 sqrt(N)) = sqrt(2 tr C^2)/(2 tr C sqrt N)
    C = np.asarray(cov)[:2, :2]
    rel_sd = np.sqrt(2 * np.trace(C @ C)) / (2 * np.trace(C) * np.sqrt(N))
    assert rel_sd < 0.01
    assert abs(rms / pred - 1) < min(0.05, 4 * rel_sd)
    # elevation-dependent sigma: RMS = sqrt(P_NN + P_EE) of the weighted covariance
    err, cov = mc_errors(jax.random.PRNGKey(1), S, p, v.received[0], v.el_rad[0],
                         v.excess_m[0], N, b_m=3.0)  # fmt: skip
    rms = np.sqrt(np.mean(np.sum(np.asarray(err)[:, :2] ** 2, -1)))
    pred = np.sqrt(cov[0, 0] + cov[1, 1])
    assert abs(rms / pred - 1) < 0.05
    assert abs(float(np.mean(np.asarray(err)[:, 0]))) < 4 * np.sqrt(cov[0, 0] / N)


def test_high_canyon_fewer_satellites_larger_hdop_and_nlos_bias(gps):
    city, sky = gps
    S = sky.positions(0.0)
    sc = vis.scene_from_city(city)
    # along the street centre line at 50 m, inside the blocks (not the cross streets)
    x_n = np.r_[np.linspace(10, 140, 8), np.linspace(180, 310, 8)]
    P = np.stack([x_n, np.zeros_like(x_n), np.full_like(x_n, 50.0)], -1)
    vo = vis.visibility_batch(vis.scene_from_city(generate.open_space()), P, S)
    vx = vis.visibility_batch(sc, P, S, nlos="exclude")
    vr = vis.visibility_batch(sc, P, S, nlos="reflect")
    n_open = np.asarray(vo.received).sum(-1)
    n_los = np.asarray(vx.received).sum(-1)
    n_ref = np.asarray(vr.received).sum(-1)
    assert np.all(n_los < n_open) and np.all(n_ref >= n_los) and np.any(n_ref > n_los)
    Gs = jax.vmap(receiver.geometry_matrix, in_axes=(None, 0))(S, jnp.asarray(P))
    h_open = np.asarray(jax.vmap(receiver.dop)(Gs, vo.received).hdop)
    h_can = np.asarray(jax.vmap(receiver.dop)(Gs, vx.received).hdop)
    ok = n_los >= 4
    assert ok.sum() >= 4
    assert np.all(h_can[ok] > h_open[ok])
    assert np.median(h_can[ok]) > 2 * np.median(h_open[ok])
    # with reflect: mean error non-zero where NLOS satellites are used, heavier tails
    n = 1000
    z_all, biased = [], 0
    for i in np.flatnonzero(n_ref >= 5):
        err, cov = mc_errors(jax.random.PRNGKey(10 + i), S, jnp.asarray(P[i]), vr.received[i],
                             vr.el_rad[i], vr.excess_m[i], n)  # fmt: skip
        err, cov = np.asarray(err), np.asarray(cov)
        z_all.append(err[:, :2] / np.sqrt(np.diag(cov)[:2]))
        if np.asarray(vr.nlos[i]).any():
            se = np.sqrt(np.diag(cov)[:2] / n)
            biased += bool(np.any(np.abs(err[:, :2].mean(0)) > 5 * se))
    assert biased >= 3
    z = np.concatenate(z_all).ravel()
    from scipy import stats

    kurt = stats.kurtosis(z, fisher=False)
    assert kurt > 3.0 + 10 * np.sqrt(24 / z.size)  # Gaussian: 3 with sd sqrt(24/N)
    assert np.mean(np.abs(z) > 3) > 3 * 0.0027


def test_helsinki_end_to_end():
    from urbannav.city.build import city_from_spec

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        city = city_from_spec({"loader": "osm", "path": "helsinki"})
    sky = sky_at(city, DEFAULT_EPOCH, constellation="gps+galileo")
    assert abs(sky.origin.lat_deg - 60.17) < 0.05
    S = sky.positions(0.0)
    sc = vis.scene_from_city(city)
    rng = np.random.default_rng(0)
    P = np.c_[rng.uniform(-300, 300, (24, 2)), np.full(24, 6.0)]
    v = vis.visibility_batch(sc, P, S, nlos="reflect", batch_size=8)
    inside = np.asarray(v.inside)
    rec = np.asarray(v.received).sum(-1)
    above = np.asarray(v.above_mask).sum(-1)
    assert np.all(rec[inside] == 0) and np.all(rec <= above)
    assert np.any(rec[~inside] < above[~inside])  # buildings hide satellites somewhere
    assert np.asarray(v.nlos).any()
    sig = receiver.sigma_el_m(v.el_rad)
    rho = jax.vmap(receiver.pseudoranges, in_axes=(0, None, 0, None, 0, 0))(
        jax.random.split(jax.random.PRNGKey(0), 24), S, jnp.asarray(P), CLOCK_M, sig, v.excess_m
    )
    fix = jax.jit(jax.vmap(receiver.wls_fix, in_axes=(None, 0, 0, 0)))(S, rho, sig, v.received)
    valid = np.asarray(fix.valid)
    np.testing.assert_array_equal(valid, rec >= 4)
    err = np.linalg.norm(np.asarray(fix.pos_m)[valid] - P[valid], axis=-1)
    assert valid.sum() >= 10 and np.all(np.isfinite(err)) and np.median(err) < 50.0
