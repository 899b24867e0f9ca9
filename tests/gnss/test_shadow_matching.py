"""Shadow matching (urbannav.gnss.shadow_matching) against independent truth on a synthetic
canyon: a street along north, 30 m wide (faces at x_E = -15 and +15), a 20 m building on the
west side and a 26 m one on the east, 600 m long. Line of sight at a point is decided here by
an independent slab test written for this geometry (a climbing ray from the street meets the
facing wall plane at t = (x_face - x_E) / u_E and is blocked when that point is on the wall:
|x_N| <= 300 and below the roof); observations from that test at the true position; the
log-likelihood and the posterior moments by hand in NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city.model import Building, make_city
from urbannav.errors import InputError
from urbannav.gnss import shadow_matching as sm
from urbannav.gnss import visibility as vis

FACE, DEPTH, HALF_LEN = 15.0, 30.0, 300.0
H_WEST, H_EAST, H_RX = 20.0, 26.0, 2.0
CITY = make_city([
    Building(np.array([[-HALF_LEN, -FACE - DEPTH], [-HALF_LEN, -FACE], [HALF_LEN, -FACE],
                       [HALF_LEN, -FACE - DEPTH]]), H_WEST),
    Building(np.array([[-HALF_LEN, FACE], [-HALF_LEN, FACE + DEPTH], [HALF_LEN, FACE + DEPTH],
                       [HALF_LEN, FACE]]), H_EAST),
])  # fmt: skip
SCENE = vis.scene_from_city(CITY)
R_SAT = 2.2e7


def ref_inside(p):
    return (
        FACE <= abs(p[1]) <= FACE + DEPTH
        and abs(p[0]) <= HALF_LEN
        and 0 <= p[2] < (H_EAST if p[1] > 0 else H_WEST)
    )


def ref_los(p, s):
    """Independent line of sight from street point ``p`` to the satellite at ``s``."""
    u = (s - p) / np.linalg.norm(s - p)
    if u[2] <= 0:
        return False
    if abs(u[1]) < 1e-15:
        return True
    face, top = (FACE, H_EAST) if u[1] > 0 else (-FACE, H_WEST)
    t = (face - p[1]) / u[1]
    n, z = p[0] + t * u[0], p[2] + t * u[2]
    return not (abs(n) <= HALF_LEN and z < top)


def sats_from(az_deg, el_deg):
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    return R_SAT * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)


# Across-street satellites whose shadow edges lie at every odd x_E from -11 to 11 m:
# east (az 90) visible west of E*, tan(el) = (H_EAST - h) / (FACE - E*); west (az 270) visible
# east of E*, tan(el) = (H_WEST - h) / (FACE + E*). Plus two along the street (no edge).
E_EAST = np.array([-11.0, -7.0, -3.0, 1.0, 5.0, 9.0])
E_WEST = np.array([-9.0, -5.0, -1.0, 3.0, 7.0, 11.0])
EL = np.r_[np.degrees(np.arctan((H_EAST - H_RX) / (FACE - E_EAST))),
           np.degrees(np.arctan((H_WEST - H_RX) / (FACE + E_WEST))), 40.0, 60.0]  # fmt: skip
AZ = np.r_[np.full(6, 90.0), np.full(6, 270.0), 0.0, 180.0]
SAT = sats_from(AZ, EL)
NS = len(SAT)
GRID = sm.make_grid(14.0, 2.0, 4.0, 4.0)  # 15 across x 3 along
A_P, B_P = 0.9, 0.2


def _run(grid):
    def f(prior, psi, sat, obs, a, b, use):
        return sm.shadow_match(SCENE, prior, psi, sat, obs, grid, p_high_los=a, p_high_nlos=b,
                               use=use, mask_deg=10.0)  # fmt: skip

    return jax.jit(f)


RUN = _run(GRID)


def by_hand_points(prior, psi, grid):
    n = np.array([-np.sin(psi), np.cos(psi), 0.0])
    t = np.array([np.cos(psi), np.sin(psi), 0.0])
    return prior + grid.across_m[:, None] * n + grid.along_m[:, None] * t


def by_hand_loglik(points, sat, obs, use, a, b):
    out = []
    for p in points:
        if ref_inside(p):
            out.append(-np.inf)
            continue
        ll = 0.0
        for i in range(len(sat)):
            if not use[i]:
                continue
            q = a if ref_los(p, sat[i]) else b
            ll += np.log(q) if obs[i] else np.log(1.0 - q)
        out.append(ll)
    return np.array(out)


def test_grid_construction():
    g = sm.make_grid(5.0, 2.0, 3.0, 1.5)
    assert sorted(set(g.across_m.tolist())) == [-4.0, -2.0, 0.0, 2.0, 4.0]
    assert sorted(set(g.along_m.tolist())) == [-3.0, -1.5, 0.0, 1.5, 3.0]
    assert len(g.across_m) == 25 and g.across_m[0] == 0.0 and g.along_m[0] == 0.0
    d = np.hypot(g.across_m, g.along_m)
    assert np.all(np.diff(d) >= 0)
    # candidate positions for a street at azimuth 0.4 rad, by hand
    prior = np.array([3.0, -2.0, 5.0])
    pts = np.asarray(sm.candidate_points(jnp.asarray(prior), 0.4, g.across_m, g.along_m))
    np.testing.assert_allclose(pts, by_hand_points(prior, 0.4, g), atol=1e-12)


def test_loglik_and_posterior_equal_by_hand():
    """Random observation (not the truth's), one satellite out of use, one below the mask,
    the prior off the street centre (some candidates inside the east building)."""
    rng = np.random.default_rng(3)
    sat = np.concatenate([SAT, sats_from(np.array([45.0]), np.array([5.0]))])
    obs = rng.random(len(sat)) < 0.5
    use = np.ones(len(sat), bool)
    use[4] = False
    prior = np.array([10.0, 6.0, H_RX])
    run = _run(GRID)
    out = run(jnp.asarray(prior), 0.0, jnp.asarray(sat), jnp.asarray(obs), 0.85, 0.3,
              jnp.asarray(use))  # fmt: skip
    pts = by_hand_points(prior, 0.0, GRID)
    np.testing.assert_allclose(np.asarray(out.points_m), pts, atol=1e-9)
    use_m = use.copy()
    use_m[-1] = False  # 5 deg: below the 10 deg mask
    np.testing.assert_array_equal(np.asarray(out.use), use_m)
    ref = by_hand_loglik(pts, sat, obs, use_m, 0.85, 0.3)
    inside = np.isinf(ref)
    assert inside.sum() == 3 * 3  # across offsets +10, +12, +14 put x_E at 16, 18, 20
    np.testing.assert_array_equal(np.asarray(out.valid), ~inside)
    ll = np.asarray(out.loglik)
    assert np.all(np.isneginf(ll[inside]))
    np.testing.assert_allclose(ll[~inside], ref[~inside], rtol=0, atol=1e-10)
    w = np.where(inside, 0.0, np.exp(ref - ref[~inside].max()))
    w /= w.sum()
    np.testing.assert_allclose(np.asarray(out.weights), w, atol=1e-12)
    abar = w @ GRID.across_m
    np.testing.assert_allclose(float(out.across_mean_m), abar, atol=1e-10)
    np.testing.assert_allclose(float(out.across_var_m2), w @ (GRID.across_m - abar) ** 2,
                               atol=1e-10)  # fmt: skip
    np.testing.assert_allclose(np.asarray(out.mean_m), w @ pts, atol=1e-9)
    best = int(np.argmax(np.where(inside, -np.inf, ref)))
    assert int(out.best_index) == best


@pytest.mark.parametrize("true_e", [-9.6, -4.3, 0.7, 4.3, 8.8, 12.4])
def test_best_candidate_recovers_true_across_position(true_e):
    """Observation: the truth's line of sight (independent test) at the true position; prior
    3.2 m off across (no candidate on a shadow edge) and 3 m along; the best candidate and
    the weighted mean within one grid spacing (2 m)."""
    truth = np.array([20.0, true_e, H_RX])
    obs = np.array([ref_los(truth, s) for s in SAT])
    prior = truth + np.array([3.0, -3.2 if true_e > 0 else 3.2, 0.0])
    out = RUN(jnp.asarray(prior), 0.0, jnp.asarray(SAT), jnp.asarray(obs), A_P, B_P,
              jnp.ones(NS, bool))  # fmt: skip
    best_e = float(out.best_m[1])
    print(
        f"true x_E {true_e:+.1f} m, prior {prior[1]:+.1f} m, best {best_e:+.1f} m, "
        f"mean {float(out.mean_m[1]):+.2f} m, sd {np.sqrt(float(out.across_var_m2)):.2f} m"
    )
    assert abs(best_e - true_e) < GRID.spacing_across_m
    assert abs(float(out.mean_m[1]) - true_e) < GRID.spacing_across_m


def test_monte_carlo_noisy_observations_beat_the_prior():
    """Observations drawn from the scoring model itself (o_i ~ Bernoulli(alpha) when the truth
    sees satellite i, Bernoulli(beta) otherwise), true x_E uniform in the street, the prior off
    by N(0, 5 m) across: the across-street RMS error of the best candidate and of the weighted
    mean against the prior's (figures in docs/gnss-defences.md)."""
    rng = np.random.default_rng(11)
    n = 100
    grid = sm.make_grid(14.0, 1.0)
    run = jax.jit(jax.vmap(
        lambda pr, ob: sm.shadow_match(SCENE, pr, 0.0, jnp.asarray(SAT), ob, grid,
                                       p_high_los=A_P, p_high_nlos=B_P),
    ))  # fmt: skip
    te = rng.uniform(-13.0, 13.0, n)
    truths = np.c_[np.zeros(n), te, np.full(n, H_RX)]
    los = np.array([[ref_los(p, s) for s in SAT] for p in truths])
    obs = rng.random((n, NS)) < np.where(los, A_P, B_P)
    prior = truths + np.c_[np.zeros(n), rng.normal(0, 5.0, n), np.zeros(n)]
    out = run(jnp.asarray(prior), jnp.asarray(obs))
    e_best = np.asarray(out.best_m)[:, 1] - te
    e_mean = np.asarray(out.mean_m)[:, 1] - te
    e_prior = prior[:, 1] - te
    rms = [float(np.sqrt(np.mean(e**2))) for e in (e_prior, e_best, e_mean)]
    z = e_mean / np.sqrt(np.asarray(out.across_var_m2) + 1.0 / 12)
    print(
        f"across RMS: prior {rms[0]:.2f} m, best {rms[1]:.2f} m, mean {rms[2]:.2f} m; "
        f"mean z^2 {np.mean(z**2):.2f}; within 1 m {np.mean(np.abs(e_best) <= 1.0):.2f}"
    )
    assert rms[1] < 0.5 * rms[0] and rms[2] < 0.5 * rms[0]


def test_all_visible_everywhere_gives_a_flat_posterior():
    """Satellites along the street and near the zenith: visible at every candidate, so every
    score is equal whatever is observed; the moments are the grid's own."""
    sat = sats_from(np.array([0.0, 180.0, 0.0, 180.0, 90.0, 270.0]),
                    np.array([20.0, 35.0, 70.0, 50.0, 89.0, 88.5]))  # fmt: skip
    truth_pts = by_hand_points(np.array([0.0, 0.0, H_RX]), 0.0, GRID)
    assert all(ref_los(p, s) for p in truth_pts for s in sat)
    obs = np.array([True, False, True, True, False, True])
    grid = GRID
    out = _run(grid)(jnp.array([0.0, 0.0, H_RX]), 0.0, jnp.asarray(sat), jnp.asarray(obs),
                     A_P, B_P, jnp.ones(6, bool))  # fmt: skip
    m = len(grid.across_m)
    np.testing.assert_allclose(np.asarray(out.weights), np.full(m, 1.0 / m), atol=1e-14)
    np.testing.assert_allclose(float(out.across_var_m2), np.var(grid.across_m), atol=1e-10)
    C = np.cov(np.stack([grid.across_m, grid.along_m]), bias=True)
    np.testing.assert_allclose(np.asarray(out.cov_street_m2), C, atol=1e-10)
    # street along north: across = x_E, along = x_N
    np.testing.assert_allclose(np.asarray(out.cov_ne_m2), C[::-1, ::-1], atol=1e-10)
    assert int(out.best_index) == 0 and float(out.best_across_m) == 0.0  # nearest the prior


def test_every_candidate_inside_a_building_is_not_ok():
    out = RUN(jnp.array([0.0, 30.0, H_RX]), 0.0, jnp.asarray(SAT), jnp.ones(NS, bool), A_P,
              B_P, jnp.ones(NS, bool))  # fmt: skip
    assert not bool(out.ok) and int(out.n_valid) == 0
    assert np.all(np.isneginf(np.asarray(out.loglik)))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(spacing_m=0.0), "spacing_m"),
        (dict(spacing_m=-1.0), "spacing_m"),
        (dict(spacing_m=float("nan")), "spacing_m"),
        (dict(spacing_along_m=0.0), "spacing_along_m"),
        (dict(half_width_m=float("nan")), "half_width_m"),
        (dict(half_length_m=-2.0), "half_length_m"),
    ],
)
def test_bad_grid_is_input_error(kwargs, field):
    args = dict(half_width_m=10.0, spacing_m=1.0, half_length_m=4.0, spacing_along_m=2.0)
    args.update(kwargs)
    with pytest.raises(InputError) as e:
        sm.make_grid(**args)
    assert e.value.field == field


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(p_high_los=1.0), "p_high_los"),
        (dict(p_high_los=0.0), "p_high_los"),
        (dict(p_high_nlos=-0.1), "p_high_nlos"),
        (dict(p_high_nlos=float("nan")), "p_high_nlos"),
        (dict(prior_m=np.array([0.0, np.nan, 2.0])), "prior_m"),
        (dict(street_azimuth_rad=float("nan")), "street_azimuth_rad"),
        (dict(observed=np.r_[np.ones(NS - 1), np.nan]), "observed"),
    ],
)
def test_bad_inputs_are_input_errors(kwargs, field):
    args = dict(prior_m=np.array([0.0, 0.0, H_RX]), street_azimuth_rad=0.0,
                observed=np.ones(NS, bool), p_high_los=A_P, p_high_nlos=B_P)  # fmt: skip
    args.update(kwargs)
    with pytest.raises(InputError) as e:
        sm.shadow_match(SCENE, args.pop("prior_m"), args.pop("street_azimuth_rad"), SAT,
                        args.pop("observed"), GRID, **args)  # fmt: skip
    assert e.value.field == field


def test_observed_from_cn0():
    o = sm.observed_from_cn0(np.array([45.0, 30.0, -np.inf, 35.0]), 35.0)
    np.testing.assert_array_equal(np.asarray(o), [True, False, False, False])
    with pytest.raises(InputError) as e:
        sm.observed_from_cn0(np.array([45.0, np.nan]), 35.0)
    assert e.value.field == "cn0_dbhz"
    with pytest.raises(InputError) as e:
        sm.observed_from_cn0(np.array([45.0]), float("nan"))
    assert e.value.field == "cn0_threshold_dbhz"
