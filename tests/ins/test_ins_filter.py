"""The INS error-state EKF (ins/filter.py) against an independent NumPy filter, and its
consistency (NEES) and bias estimation against a flown truth with a simulated catalogue IMU."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from ins_reference import NumpyEsEkf as _NumpyEsEkf
from ins_truth import flight
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from urbannav.ins import filter as insf
from urbannav.ins import imu_errors
from urbannav.ins import mechanisation as me
from urbannav.ins.imu_catalogue import resolve_imu

G = me.G_MPS2
DT = 0.01  # IMU at 100 Hz
GPS_EVERY = 100  # GPS position fixes at 1 Hz
GPS_SIGMA = 2.5  # m, per axis
PART = "adis16465-1"


@functools.lru_cache(maxsize=1)
def _truth(duration_s=60.0):
    """The flown truth (spiral dive, ins_truth.flight) at 100 Hz: times, ideal IMU samples and
    the NED position, velocity and attitude (SciPy rotations, body to NED) at every sample."""
    t, X, U, fb, wb = flight(duration_s, DT)
    p = np.stack([X[:, 0], X[:, 1], -X[:, 2]], 1)
    R = Rotation.from_euler("ZYX", X[:, [8, 7, 6]])
    v_b = np.stack(
        [
            X[:, 3] * np.cos(X[:, 4]) * np.cos(X[:, 5]),
            X[:, 3] * np.sin(X[:, 5]),
            X[:, 3] * np.sin(X[:, 4]) * np.cos(X[:, 5]),
        ],
        1,
    )
    return t, fb, wb, p, R.apply(v_b), R


def _spec(part, **overrides):
    """The catalogue part without scale-factor and misalignment errors (the 15-state filter
    does not estimate them)."""
    base = dict(
        gyro_scale_factor_ppm=0.0,
        gyro_misalignment_mrad=0.0,
        accel_scale_factor_ppm=0.0,
        accel_misalignment_mrad=0.0,
    )
    base.update(overrides)
    return resolve_imu(part=part, **base)


def _p0(spec):
    """Prior covariance: 3 m, 0.3 m/s, 10 mrad roll / pitch and 30 mrad yaw, and the biases'
    turn-on plus Gauss-Markov variances."""
    ba = np.square(spec.accel_turn_on_bias_mps2) + np.square(spec.accel_bias_instability_mps2)
    bg = np.square(spec.gyro_turn_on_bias_rps) + np.square(spec.gyro_bias_instability_rps)
    d = np.concatenate(
        [np.full(3, 3.0**2), np.full(3, 0.3**2), [0.01**2, 0.01**2, 0.03**2], ba, bg]
    )
    return np.diag(d)


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _q_jax(R: Rotation):
    """SciPy rotation -> (w, x, y, z) quaternion(s)."""
    q = R.as_quat()
    return q[..., [3, 0, 1, 2]]


def _R_np(q):
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


# ------------------------------------------------------------------------------------------
# 1. an independent NumPy error-state EKF on the same samples
# ------------------------------------------------------------------------------------------


LEVER_B = np.array([0.3, -0.1, -0.2])  # GNSS antenna from the IMU, body axes (m)
R_VEL = np.array([[0.04, 0.01, 0.0], [0.01, 0.04, 0.0], [0.0, 0.0, 0.09]])  # (m/s)^2


@functools.partial(jax.jit, static_argnames=("every", "exact"))
def _run_mixed(state0, fm, wm, z_pos, z_vel, pos_valid, vel_valid, params, every, exact):
    """The JAX filter over ``n_ep`` epochs of ``every`` IMU samples (``fm``, ``wm`` (n_ep,
    every, 3), the samples at t_1 ..), each epoch ending with a lever-armed position fix
    (sigma form) and a velocity fix (full R), masked by their valid flags."""
    sigma = jnp.full(3, GPS_SIGMA)

    def epoch(st, xs):
        f, w, zp, zv, vp, vv = xs

        def imu(s, fw):
            return insf.predict(s, fw[0], fw[1], params, DT, exact), None

        st, _ = jax.lax.scan(imu, st, (f, w))
        h, H = insf.position_measurement(st, jnp.asarray(LEVER_B))
        st, nu_p, nis_p = insf.update(st, zp, h, H, sigma, vp)
        h, H = insf.velocity_measurement(st)
        st, nu_v, nis_v = insf.update(st, zv, h, H, jnp.asarray(R_VEL), vv)
        return st, (st, nis_p, nis_v)

    _, out = jax.lax.scan(epoch, state0, (fm, wm, z_pos, z_vel, pos_valid, vel_valid))
    return out


@functools.cache
def _mixed_case(exact: bool):
    """30 s of the flight with the full catalogue IMU (scale and misalignment included: the
    comparison is of two implementations, not of the model), position fixes at 2 Hz (one
    masked), velocity fixes at 1 Hz; the JAX and NumPy filters' outputs at every epoch."""
    t, fb, wb, p_t, v_t, R_t = _truth()
    n = 3001
    every = 50
    spec = resolve_imu(part=PART)
    params = imu_errors.imu_params(spec, jnp.float64)
    fm, wm = imu_errors.simulate(
        params, jax.random.key(3), jnp.asarray(fb[:n]), jnp.asarray(wb[:n]), DT
    )
    fm, wm = np.asarray(fm), np.asarray(wm)
    n_ep = (n - 1) // every
    idx = np.arange(1, n_ep + 1) * every
    rng = np.random.default_rng(11)
    z_pos = p_t[idx] + R_t[idx].apply(LEVER_B) + GPS_SIGMA * rng.standard_normal((n_ep, 3))
    z_vel = v_t[idx] + rng.multivariate_normal(np.zeros(3), R_VEL, n_ep)
    pos_valid = np.ones(n_ep, bool)
    pos_valid[17] = False
    vel_valid = np.arange(n_ep) % 2 == 1
    P0 = _p0(spec)
    d0 = np.array([2.0, -1.5, 1.0, 0.2, -0.1, 0.05])
    R0 = Rotation.from_rotvec([-0.008, 0.006, 0.02]) * R_t[0]
    nav0 = me.NavState(
        jnp.asarray(p_t[0] - d0[:3]), jnp.asarray(v_t[0] - d0[3:]), jnp.asarray(_q_jax(R0))
    )
    st0 = insf.init(nav0, jnp.zeros(3), jnp.zeros(3), jnp.asarray(P0), fm[0], wm[0])
    out_st, nis_p, nis_v = _run_mixed(
        st0,
        jnp.asarray(fm[1:].reshape(n_ep, every, 3)),
        jnp.asarray(wm[1:].reshape(n_ep, every, 3)),
        jnp.asarray(z_pos),
        jnp.asarray(z_vel),
        jnp.asarray(pos_valid),
        jnp.asarray(vel_valid),
        params,
        every,
        exact,
    )
    ref = _NumpyEsEkf(spec, p_t[0] - d0[:3], v_t[0] - d0[3:], R0, P0, fm[0], wm[0], exact)
    rows = []
    for e in range(n_ep):
        for k in range(e * every + 1, (e + 1) * every + 1):
            ref.predict(fm[k], wm[k], DT)
        nis = [np.nan, np.nan]
        if pos_valid[e]:
            h, H = ref.position(LEVER_B)
            nis[0] = ref.update(z_pos[e], h, H, GPS_SIGMA**2 * np.eye(3))[1]
        if vel_valid[e]:
            H = np.zeros((3, 15))
            H[:, 3:6] = np.eye(3)
            nis[1] = ref.update(z_vel[e], ref.v, H, R_VEL)[1]
        rows.append((ref.p, ref.v, _q_jax(ref.R), ref.ba, ref.bg, ref.P, *nis))
    ref_out = [np.stack([r[i] for r in rows]) for i in range(8)]
    return out_st, np.asarray(nis_p), np.asarray(nis_v), ref_out, p_t[idx]


def _rel(a, b, scale):
    return float(np.max(np.abs(np.asarray(a) - b) / scale))


def test_matches_an_independent_numpy_error_state_ekf():
    """Same IMU samples and fixes through the JAX filter and the NumPy one: nominal state, P
    and NIS agree to float64 round-off at every epoch of 30 s (60 epochs; exact Van Loan and
    the first-order pair): below 1e-8 relative to each quantity's scale (p: 1 km, v: 50 m/s,
    biases and P: the filter's own sigmas; measured figures in docs/ins.md)."""
    for exact in (True, False):
        st, nis_p, nis_v, (p, v, q, ba, bg, P, rnp, rnv), p_true = _mixed_case(exact)
        nom = st.nominal
        # the filter does its job at all (not two copies of one mistake): within 10 m
        assert np.abs(np.asarray(nom.nav.p_n) - p_true).max() < 10.0
        # masked updates: NaN exactly where the reference skipped the fix
        np.testing.assert_array_equal(np.isnan(nis_p), np.isnan(rnp))
        np.testing.assert_array_equal(np.isnan(nis_v), np.isnan(rnv))
        sd = np.sqrt(np.diagonal(P, axis1=1, axis2=2))
        ok_p, ok_v = ~np.isnan(rnp), ~np.isnan(rnv)
        errs = {
            "p": _rel(nom.nav.p_n, p, 1e3),
            "v": _rel(nom.nav.v_n, v, 50.0),
            "q": float(np.max((_R_np(np.asarray(nom.nav.q_nb)) * _R_np(q).inv()).magnitude())),
            "b_a": _rel(nom.b_a, ba, sd[:, None, 9]),
            "b_g": _rel(nom.b_g, bg, sd[:, None, 12]),
            "P": _rel(st.P, P, sd[:, :, None] * sd[:, None, :]),
            "nis": max(_rel(nis_p[ok_p], rnp[ok_p], 1.0), _rel(nis_v[ok_v], rnv[ok_v], 1.0)),
        }
        assert max(errs.values()) < 1e-8, (exact, errs)


# ------------------------------------------------------------------------------------------
# 2-3. Monte Carlo against the truth: NEES band and bias estimation
# ------------------------------------------------------------------------------------------

RUNS = 50
MC_SECONDS = 60.0


def _filter_params(spec):
    """The filter's IMU model of the truth's bias ``b = b_to + b_gm`` (turn-on constant plus a
    Gauss-Markov of sigma s, time T): a random constant with a random-walk driving noise of the
    Gauss-Markov's PSD 2 s^2 / T (exact over t << T = 100 s to first order in t / T; the
    prior holds both variances, :func:`_p0`)."""
    p = imu_errors.imu_params(spec, jnp.float64)

    def triad(tp):
        big = jnp.full(3, 1e12)
        return tp._replace(
            gm_tau_s=big,
            gm_sigma=jnp.zeros(3),
            random_walk=jnp.sqrt(2.0 * tp.gm_sigma**2 / tp.gm_tau_s + tp.random_walk**2),
        )

    return imu_errors.ImuParams(triad(p.accel), triad(p.gyro))


@functools.partial(jax.jit, static_argnames=("every", "exact"))
def _run_mc(keys, d0, z_noise, P0, fb, wb, p_t, v_t, q_t, truth_params, params, every, exact):
    """``RUNS`` flights (vmap over ``keys`` (N,), initial errors ``d0`` (N, 9), GPS noise
    ``z_noise`` (N, n_ep, 3)): the simulated IMU, the filter with a position fix every
    ``every`` samples; the filter's nominal state and P at every epoch (after the fix), and the
    truth's total bias (the IMU simulated with zero inputs and zero white noise: its own PRNG
    streams make that the same turn-on, Gauss-Markov and random-walk draws)."""
    n_ep = z_noise.shape[1]
    quiet = truth_params._replace(
        accel=truth_params.accel._replace(noise_density=jnp.zeros(3)),
        gyro=truth_params.gyro._replace(noise_density=jnp.zeros(3)),
    )
    idx = jnp.arange(n_ep) * every

    def one(key, d, zn):
        fm, wm = imu_errors.simulate(truth_params, key, fb, wb, DT)
        b_a, b_g = imu_errors.simulate(quiet, key, jnp.zeros_like(fb), jnp.zeros_like(wb), DT)
        q0 = me.quat_mul(me.quat_from_rotvec(-d[6:9]), q_t[0])
        nav0 = me.NavState(p_t[0] - d[0:3], v_t[0] - d[3:6], q0)
        st = insf.init(nav0, jnp.zeros(3), jnp.zeros(3), P0, fm[0], wm[0])
        st, _, _ = insf.update(st, p_t[0] + zn[0], *insf.position_measurement(st), GPS_SIGMA)
        f = fm[1 : 1 + (n_ep - 1) * every].reshape(n_ep - 1, every, 3)
        w = wm[1 : 1 + (n_ep - 1) * every].reshape(n_ep - 1, every, 3)

        def epoch(s, xs):
            fe, we, z = xs

            def imu(s, fw):
                return insf.predict(s, fw[0], fw[1], params, DT, exact), None

            s, _ = jax.lax.scan(imu, s, (fe, we))
            s, _, nis = insf.update(s, z, *insf.position_measurement(s), GPS_SIGMA)
            return s, (s, nis)

        _, (out, nis) = jax.lax.scan(epoch, st, (f, w, p_t[idx[1:]] + zn[1:]))
        out = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), st, out)
        return out.nominal, out.P, b_a[idx], b_g[idx]

    return jax.vmap(one)(keys, d0, z_noise)


@functools.cache
def _mc(part):
    """The Monte Carlo: ``RUNS`` flights of 60 s of the spiral dive, the catalogue ``part``
    without scale and misalignment errors (turn-on bias, Gauss-Markov bias, white noise),
    position fixes at 1 Hz, sigma 2.5 m; initial errors drawn from P0; the first-order ``(Phi,
    Qd)`` (at 100 Hz the same NEES as Van Loan's to the figures quoted, and some 15 times
    cheaper under vmap: Van Loan's 30 x 30 expm per step took ~35 s for the 50 runs on the
    2-core machine; the exact path is the one the NumPy comparison checks). Returns the errors (N, n_ep, 15) of the truth about the nominal state at the
    epochs, the filter's P there (N, n_ep, 15, 15), the truth's turn-on biases (N, 6), the
    filter's final bias estimates (N, 6) and the spec."""
    t, fb, wb, p_t, v_t, R_t = _truth()
    n = int(round(MC_SECONDS / DT)) + 1
    spec = _spec(part)
    truth_params = imu_errors.imu_params(spec, jnp.float64)
    params = _filter_params(spec)
    P0 = _p0(spec)
    n_ep = (n - 1) // GPS_EVERY + 1
    rng = np.random.default_rng(2027)
    d0 = rng.standard_normal((RUNS, 9)) * np.sqrt(np.diag(P0)[:9])
    z_noise = GPS_SIGMA * rng.standard_normal((RUNS, n_ep, 3))
    keys = jax.random.split(jax.random.key(5), RUNS)
    q_t = _q_jax(R_t)
    nom, P, b_a, b_g = _run_mc(
        keys,
        jnp.asarray(d0),
        jnp.asarray(z_noise),
        jnp.asarray(P0),
        jnp.asarray(fb[:n]),
        jnp.asarray(wb[:n]),
        jnp.asarray(p_t[:n]),
        jnp.asarray(v_t[:n]),
        jnp.asarray(q_t[:n]),
        truth_params,
        params,
        GPS_EVERY,
        False,
    )
    idx = np.arange(n_ep) * GPS_EVERY
    err = np.concatenate(
        [
            p_t[idx][None] - np.asarray(nom.nav.p_n),
            v_t[idx][None] - np.asarray(nom.nav.v_n),
            np.stack(
                [
                    (R_t[idx] * _R_np(np.asarray(nom.nav.q_nb[r])).inv()).as_rotvec()
                    for r in range(RUNS)
                ]
            ),
            np.asarray(b_a) - np.asarray(nom.b_a),
            np.asarray(b_g) - np.asarray(nom.b_g),
        ],
        axis=2,
    )
    consts = jax.vmap(lambda k: imu_errors.draw_constants(truth_params, jax.random.fold_in(k, 0)))(
        keys
    )
    turn_on = np.concatenate([np.asarray(consts.accel_bias), np.asarray(consts.gyro_bias)], 1)
    b_hat_end = np.concatenate([np.asarray(nom.b_a[:, -1]), np.asarray(nom.b_g[:, -1])], 1)
    return err, np.asarray(P), turn_on, b_hat_end, spec


def _nees(err, P, sl=slice(0, 15)):
    """NEES (N, n_ep) of the errors in the states ``sl``."""
    e = err[..., sl]
    Ps = P[..., sl, sl]
    return np.einsum("rki,rki->rk", e, np.linalg.solve(Ps, e[..., None])[..., 0])


def _band(dof):
    lo, hi = chi2.ppf([0.025, 0.975], RUNS * dof)
    return lo / RUNS, hi / RUNS


def _band_fraction(part):
    err, P, *_ = _mc(part)
    lo, hi = _band(15)
    nees = _nees(err, P).mean(0)
    return np.mean((nees > lo) & (nees < hi)), (lo, hi, nees.min(), nees.mean(), nees.max())


def test_nees_in_its_chi_square_band():
    """The 15-state NEES (truth about the nominal state, the filter's P) averaged over 50 runs
    of the HG4930 (tactical) lies in its two-sided 95 % band (chi-square of 50 x 15 degrees of
    freedom, / 50: [13.5, 16.6]) at >= 90 % of the 61 epochs (t = 0 .. 60 s, after each fix;
    measured 100 %, mean 15.4). The ADIS16465-1's 0.2 deg/s gyro turn-on bias is outside what
    this first-order filter tracks consistently (docs/ins.md), so its NEES is not asserted."""
    inside, info = _band_fraction("hg4930")
    assert inside >= 0.9, (inside, info)


def test_biases_converge_to_the_turn_on_biases():
    """ADIS16465-1 (turn-on biases 2 mg, 0.2 deg/s per axis), 50 runs of the 60 s spiral dive
    with 1 Hz fixes: the final bias estimates lie within 3 sigma (the filter's sigma with the
    Gauss-Markov part's stationary sigma added) of the truth's turn-on biases in >= 47 of 50
    runs per axis (a consistent filter: 49.9 expected), and the observable ones have converged:
    the gyro sigmas to < 0.15 of the prior, the vertical accelerometer's to < 0.5 (measured in
    docs/ins.md; the horizontal accelerometer biases trade against tilt in 60 s of flight and
    stay near their prior)."""
    err, P, turn_on, b_hat, spec = _mc("adis16465-1")
    gm = np.concatenate([spec.accel_bias_instability_mps2, spec.gyro_bias_instability_rps])
    var = np.diagonal(P[:, -1], axis1=1, axis2=2)[:, 9:15]
    z = (turn_on - b_hat) / np.sqrt(var + gm**2)
    within = np.sum(np.abs(z) < 3.0, axis=0)
    assert within.min() >= 47, (within, np.sqrt(np.mean(z**2, 0)))
    shrink = np.sqrt(var.mean(0) / np.diag(_p0(spec))[9:15])
    assert shrink[3:].max() < 0.15 and shrink[2] < 0.5, shrink


def test_first_predict_without_a_start_sample_is_a_rectangle_step():
    """``init`` without the t_0 sample: the first predict uses its own sample at both ends,
    the same as starting from that sample; later predicts use the kept sample."""
    spec = resolve_imu(part=PART)
    params = imu_errors.imu_params(spec, jnp.float64)
    nav0 = me.NavState(jnp.zeros(3), jnp.array([30.0, 0.0, 0.0]), jnp.array([1.0, 0, 0, 0]))
    P0 = jnp.asarray(_p0(spec))
    f1, w1 = jnp.array([0.3, -0.1, -9.7]), jnp.array([0.01, 0.2, -0.05])
    a = insf.predict(insf.init(nav0, jnp.zeros(3), jnp.zeros(3), P0), f1, w1, params, DT)
    b = insf.predict(insf.init(nav0, jnp.zeros(3), jnp.zeros(3), P0, f1, w1), f1, w1, params, DT)
    c = insf.predict(
        insf.init(nav0, jnp.zeros(3), jnp.zeros(3), P0, 0 * f1, w1), f1, w1, params, DT
    )
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # and the start sample matters when given: trapezoid of 0 and f1 in the velocity
    dv = np.asarray(c.nominal.nav.v_n - a.nominal.nav.v_n)
    np.testing.assert_allclose(dv, -0.5 * np.asarray(f1) * DT, atol=1e-6)


def test_position_and_velocity_rows_against_finite_differences():
    """``H`` of the lever-armed position fix and of the velocity fix against central
    differences of ``h`` at the true state ``x_hat (+) dx`` built with SciPy (``C = exp([dtheta
    x]) C_hat``), per error component (step 1e-6): agreement to 1e-8."""
    q = me.quat_from_euler(0.5, -0.3, 2.0)
    nav = me.NavState(jnp.array([5.0, -3.0, -80.0]), jnp.array([20.0, 4.0, -1.0]), q)
    st = insf.init(nav, jnp.zeros(3), jnp.zeros(3), jnp.eye(15))
    h, H = insf.position_measurement(st, jnp.asarray(LEVER_B))
    hv, Hv = insf.velocity_measurement(st)
    R_hat = _R_np(np.asarray(q))

    def true_h(dx):
        R = Rotation.from_rotvec(dx[6:9]) * R_hat
        return np.concatenate(
            [np.asarray(nav.p_n) + dx[0:3] + R.apply(LEVER_B), np.asarray(nav.v_n) + dx[3:6]]
        )

    np.testing.assert_allclose(true_h(np.zeros(15)), np.concatenate([h, hv]), atol=1e-12)
    eps = 1e-6
    num = np.zeros((6, 15))
    for j in range(15):
        e = np.zeros(15)
        e[j] = eps
        num[:, j] = (true_h(e) - true_h(-e)) / (2 * eps)
    np.testing.assert_allclose(np.vstack([H, Hv]), num, atol=1e-8)
