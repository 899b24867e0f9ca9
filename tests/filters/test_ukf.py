"""UKF (scaled unscented transform) against the textbook UT, the closed-form Kalman filter (with
and without stochastic cloning), a large-ensemble ENKF on a range measurement, a long PSD run,
and its options."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filters_testkit import (
    Q_CV,
    arrival_arrays,
    kf_reference,
    linear_step,
    make_measurements,
    simulate_linear,
)
from pydantic import ValidationError

from urbannav.errors import InputError
from urbannav.filters import ekf, enkf, registry, ukf
from urbannav.measurement import MeasModel


class Sensor(NamedTuple):
    """The fields filters_testkit reads (as fusion.FusedSensor)."""

    name: str
    idx: tuple[int, ...]
    period_steps: int
    phase_steps: int = 0
    delay_steps: int = 0


# ----------------------------------------------------------------------------- the transform
@pytest.mark.parametrize(
    "abk", [(1e-3, 2.0, 0.0), (1.0, 2.0, 0.0), (0.5, 0.0, 1.0), (1.0, 0.5, -1.0)]
)
def test_centred_moments_equal_textbook_weighted_sums(abk):
    """The deviation form of :func:`ukf.moments` equals Σ Wm Y, Σ Wc (Y − ȳ)(Y − ȳ)ᵀ and
    Σ Wc (X − x)(Y − ȳ)ᵀ, evaluated in extended precision (the textbook sums cancel ~1e6 for
    alpha = 1e-3)."""
    a, b, k = abk
    nx = 4
    rng = np.random.default_rng(1)
    xb = jnp.asarray(rng.standard_normal(nx))
    G = rng.standard_normal((nx, nx))
    Pb = jnp.asarray(G @ G.T + 0.1 * np.eye(nx))

    def f(x):
        return jnp.stack([jnp.sin(x[0]) * x[1], x[2] ** 2, jnp.exp(0.3 * x[3]) + x[0] * x[2]])

    p = ukf.ut_params(nx, a, b, k)

    @jax.jit
    def ours(xb, Pb):
        X = ukf.sigma_points(xb, Pb, p)[0]
        return ukf.unscented_transform(f, xb, Pb, a, b, k), X, jax.vmap(f)(X)

    (ybar, Pyy, Pxy), X, Y = ours(xb, Pb)
    Y = np.asarray(Y, np.longdouble)
    X = np.asarray(X, np.longdouble)
    lam = np.longdouble(a) ** 2 * (nx + k) - nx
    Wm = np.full(2 * nx + 1, 1 / (2 * (nx + lam)))
    Wm[0] = lam / (nx + lam)
    Wc = Wm.copy()
    Wc[0] += 1 - np.longdouble(a) ** 2 + b
    ym = Wm @ Y
    Pr = (Wc[:, None] * (Y - ym)).T @ (Y - ym)
    Pxr = (Wc[:, None] * (X - X[0])).T @ (Y - ym)
    np.testing.assert_allclose(ybar, ym.astype(float), rtol=0, atol=1e-12)
    np.testing.assert_allclose(Pyy, Pr.astype(float), rtol=0, atol=1e-11 * np.abs(Pr).max())
    np.testing.assert_allclose(Pxy, Pxr.astype(float), rtol=0, atol=1e-12)
    Wm_j, Wc_j, gamma = ukf.weights(nx, a, b, k)
    np.testing.assert_allclose(Wm_j, Wm.astype(float), rtol=1e-12)
    np.testing.assert_allclose(Wc_j, Wc.astype(float), rtol=1e-12)
    assert math.isclose(gamma, p.gamma, rel_tol=1e-12)


# ----------------------------------------------------------------------------- linear-Gaussian
def _numpy_kf(x0, P0, A, B, Q, H, R, us, zs, valid):
    x, P, out = x0.copy(), P0.copy(), []
    for k in range(len(us)):
        x = A @ x + B @ us[k]
        P = A @ P @ A.T + Q
        nis = np.nan
        if valid[k]:
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            nu = zs[k] - H @ x
            nis = nu @ np.linalg.solve(S, nu)
            x = x + K @ nu
            P = (np.eye(len(x)) - K @ H) @ P @ (np.eye(len(x)) - K @ H).T + K @ R @ K.T
        out.append((x, P, nis))
    return out


@pytest.mark.parametrize("path", ["selection", "h"])
def test_equals_kalman_filter_on_random_linear_gaussian_system(path):
    rng = np.random.default_rng(3)
    nx, nu, n = 5, 2, 60
    A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
    A *= 1.02 / max(abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((nx, nu))
    G = rng.standard_normal((nx, nx))
    Q = 0.01 * (G @ G.T) + 1e-3 * np.eye(nx)
    G = rng.standard_normal((nx, nx))
    P0 = G @ G.T + 0.5 * np.eye(nx)
    x0 = rng.standard_normal(nx)
    if path == "selection":
        idx = (0, 2, 3)
        H = np.eye(nx)[list(idx)]
        model = MeasModel(idx=idx)
    else:  # a general H through the sigma points
        H = rng.standard_normal((3, nx))
        Hj = jnp.asarray(H)
        model = MeasModel(h=lambda x, aux: Hj @ x)
    sig = np.array([0.3, 0.5, 0.2])
    us = rng.standard_normal((n, nu))
    zs = rng.standard_normal((n, 3)) * 2
    valid = rng.random(n) > 0.3
    zs[~valid] = np.nan  # invalid measurements may carry NaN
    ref = _numpy_kf(x0, P0, A, B, Q, H, np.diag(sig**2), us, zs, valid)

    est = ukf.build(alpha=0.5, draw_initial=False)
    Aj, Bj = jnp.asarray(A), jnp.asarray(B)

    def body(st, inp):
        u, z, v = inp
        st = est.predict(st, u, lambda x, u: Aj @ x + Bj @ u, jnp.asarray(Q))
        st, info = est.update(st, model, z, jnp.asarray(sig), v)
        return st, (st.x, st.P, info.nis, info.innovation)

    st0 = est.init(jax.random.key(0), jnp.asarray(x0), jnp.asarray(P0))
    _, (X, P, nis, innov) = jax.jit(lambda s: jax.lax.scan(body, s, (us, zs, valid)))(st0)
    err_x = np.abs(np.asarray(X) - np.array([r[0] for r in ref])).max()
    err_P = np.abs(np.asarray(P) - np.array([r[1] for r in ref])).max()
    np.testing.assert_allclose(X, np.array([r[0] for r in ref]), rtol=0, atol=1e-10)
    np.testing.assert_allclose(P, np.array([r[1] for r in ref]), rtol=0, atol=1e-10)
    np.testing.assert_allclose(nis, np.array([r[2] for r in ref]), rtol=0, atol=1e-9)
    assert np.all(np.isnan(np.asarray(innov)[~valid])) and np.all(np.isfinite(X))
    print(f"UKF vs KF ({path}): max |dx| {err_x:.1e}, max |dP| {err_P:.1e}")


N_DELAY = 40
X0_CV = np.array([0.0, 0.0, 2.0, 1.0])
P0_CV = np.diag([1.0, 1.0, 0.5, 0.5])


def _where(c, a, b):
    return jax.tree.map(lambda u, v: jnp.where(c, u, v), a, b)


def _run_delayed(est, sensors, sigmas, us, meas, models):
    """A minimal engine as one jitted scan: each step predict; per sensor fuse what arrives
    (against the clone taken at its acquisition when delayed, then release that slot), then
    clone at an acquisition (round-robin slots). Returns the augmented (x, P) after each step."""
    Qj = jnp.asarray(Q_CV)
    arrs = arrival_arrays(meas, sensors, sigmas, N_DELAY)
    ks = np.arange(1, N_DELAY + 1)
    sched, off = [], 0
    for s in sensors:
        c = -(-s.delay_steps // s.period_steps)
        acq = np.array([k in meas[s.name] for k in ks])
        slot_acq = off + ((ks - s.phase_steps) // s.period_steps) % max(c, 1)
        slot_arr = off + ((ks - s.delay_steps - s.phase_steps) // s.period_steps) % max(c, 1)
        sched.append((jnp.asarray(acq), jnp.asarray(slot_acq), jnp.asarray(slot_arr)))
        off += c

    def body(st, inp):
        u, arr, sch = inp
        st = est.predict(st, u, linear_step, Qj)
        for s, model, (z, sig, valid), (acq, slot_acq, slot_arr) in zip(
            sensors, models, arr, sch, strict=True
        ):
            if s.delay_steps == 0:
                st, _ = est.update(st, model, z, sig, valid)
                continue
            st, _ = est.update(st, model, z, sig, valid, slot_arr)  # traced slot index
            st = _where(valid, est.release(st, slot_arr), st)
            st = _where(acq, est.clone(st, slot_acq), st)
        return st, (st.x, st.P)

    st0 = est.init(jax.random.key(0), jnp.asarray(X0_CV), jnp.asarray(P0_CV), off)
    run = jax.jit(lambda st: jax.lax.scan(body, st, (jnp.asarray(us), arrs, tuple(sched)))[1])
    x, P = run(st0)
    return np.asarray(x), np.asarray(P)


def test_cloning_equals_kalman_filter_fused_at_acquisition():
    """Cloning at acquisition and fusing against the slot at arrival is exact on a linear system:
    the current block equals the closed-form KF that fused every fix acquired up to k − delay at
    its acquisition (filters_testkit.kf_reference), and the whole augmented state (5 slots)
    equals the EKF's (the exact augmented-state KF here) at every step. Velocity every step
    through the linear selection; position fixes every 4 steps, 8 late, through ``h`` (sigma
    points of the slot; 2 slots, a slot released and re-cloned in the same step); north fixes
    every 3 steps, 7 late, through the selection (3 slots)."""
    rng = np.random.default_rng(0)
    us = 0.2 * rng.standard_normal((N_DELAY, 2))
    xs = simulate_linear(rng, X0_CV, N_DELAY, us)
    sensors = (
        Sensor("vel", (2, 3), 1),
        Sensor("pos", (0, 1), 4, 2, 8),
        Sensor("north", (0,), 3, 1, 7),
    )
    sigmas = (np.array([0.3, 0.3]), np.array([0.4, 0.5]), np.array([0.3]))
    meas = make_measurements(rng, xs, sensors, sigmas, N_DELAY)
    models = (MeasModel(idx=(2, 3)), MeasModel(h=lambda x, aux: x[:2]), MeasModel(idx=(0,)))
    x, P = _run_delayed(ukf.build(alpha=1.0, draw_initial=False), sensors, sigmas, us, meas, models)
    xe, Pe = _run_delayed(ekf.build(draw_initial=False), sensors, sigmas, us, meas, models)
    assert x.shape[1] == 4 * (1 + 2 + 3)
    ex = eP = 0.0
    for k in range(1, N_DELAY + 1):
        cut = {"pos": k - 8, "north": k - 7}
        xr, Pr = kf_reference(X0_CV, P0_CV, us, meas, sensors, sigmas, k, cutoff=cut)
        ex = max(ex, np.abs(x[k - 1, :4] - xr[-1]).max())
        eP = max(eP, np.abs(P[k - 1, :4, :4] - Pr[-1]).max())
    ax, aP = np.abs(x - xe).max(), np.abs(P - Pe).max()
    print(
        f"cloning: vs KF |dx| {ex:.1e} |dP| {eP:.1e}; augmented vs EKF |dx| {ax:.1e} |dP| {aP:.1e}"
    )
    assert max(ex, eP, ax, aP) < 1e-10, (ex, eP, ax, aP)
    # the delayed fixes did arrive and change the estimate (vs. the KF without them)
    xn, _ = kf_reference(
        X0_CV, P0_CV, us, meas, sensors, sigmas, N_DELAY, cutoff={"pos": 0, "north": 0}
    )
    assert np.abs(x[-1, :4] - xn[-1]).max() > 1e-3


def test_invalid_update_is_masked_even_on_an_empty_slot_and_clone_keeps_the_state_type():
    est = ukf.build(alpha=1.0, draw_initial=False)
    st = est.init(None, jnp.arange(4.0), jnp.diag(jnp.arange(1.0, 5.0)), 2)
    rng_model = MeasModel(h=lambda x, aux: jnp.sqrt(x[0] ** 2 + x[1] ** 2 + 1.0)[None])
    for model in (rng_model, MeasModel(idx=(0,))):
        upd = jax.jit(est.update, static_argnums=(1,))
        for slot in (None, jnp.int32(1)):  # the slot is empty: P_bb = 0
            z, sig = jnp.array([jnp.nan]), jnp.array([jnp.nan])
            out, info = upd(st, model, z, sig, jnp.asarray(False), slot)
            np.testing.assert_array_equal(out.x, st.x)
            np.testing.assert_array_equal(out.P, st.P)
            assert np.isnan(info.nis) and np.all(np.isnan(info.innovation))
    c = est.clone(st, 1)
    assert isinstance(c, ukf.UKFState) and bool(est.occupied(c)[1])
    np.testing.assert_array_equal(c.P[8:, 8:], st.P[:4, :4])
    r = est.release(c, 1)
    assert isinstance(r, ukf.UKFState) and not bool(est.occupied(r)[1])
    xm, sd = est.mean_std(st)
    np.testing.assert_allclose(sd, np.sqrt(np.arange(1.0, 5.0)))


# ----------------------------------------------------------------------------- nonlinear range
BEACON = np.array([0.0, 0.0])


def _range(x, aux=None):
    return jnp.sqrt(jnp.sum((x - jnp.asarray(BEACON, x.dtype)) ** 2))[None]


def _range_prior():
    # 16 m from the beacon, sd 3 m across the line of sight and 1 m along it, rotated by 0.5 rad
    # and slightly correlated: the range's curvature sd^2 / (2 r) = 0.28 m is about the
    # measurement's sd (0.3 m), so the linearised (EKF) update is visibly biased.
    c, s = math.cos(0.5), math.sin(0.5)
    Rt = np.array([[c, -s], [s, c]])
    x0 = Rt @ np.array([16.0, 0.0])
    P = Rt @ np.diag([1.0, 9.0]) @ Rt.T + np.array([[0.0, 0.2], [0.2, 0.0]])
    return x0, P, np.array([0.3]), np.array([16.5])


def _stats(x, P):
    return np.array([x[0], x[1], P[0, 0], P[0, 1], P[1, 1]])


@pytest.fixture(scope="module")
def enkf_range_runs():
    """R = 8 independent exact-R ENKF analyses with N = 1e5 members each: (R, 5) statistics."""
    x0, P, sig, z = _range_prior()

    @jax.jit
    def one(key):
        k0, k1 = jax.random.split(key)
        st = enkf.init(k0, jnp.asarray(x0), jnp.asarray(P), 100_000)
        st, _ = enkf.analysis(st, z, sigma=sig, key=k1, variant="exact-r", h=_range)
        return enkf.mean_cov(st)

    return np.array(
        [_stats(*map(np.asarray, one(k))) for k in jax.random.split(jax.random.key(5), 8)]
    )


def _one_update(est):
    x0, P, sig, z = _range_prior()

    @jax.jit
    def go(x0, P):
        st = est.init(None, x0, P)
        st, _ = est.update(st, MeasModel(h=_range), jnp.asarray(z), jnp.asarray(sig))
        return est.mean_cov(st)

    return _stats(*map(np.asarray, go(jnp.asarray(x0), jnp.asarray(P))))


@pytest.mark.parametrize("alpha", [1.0, 0.5, 1e-3])
def test_range_update_matches_large_ensemble_enkf(enkf_range_runs, alpha):
    """For N → ∞ the exact-R ENKF analysis is the Gaussian linear-MMSE update with the prior's
    exact moments of h (K = C_xz (C_zz + R)⁻¹); the UKF approximates those moments by the UT.

    Tolerance: ``se`` is the standard error of one N = 1e5 analysis, per statistic (posterior
    mean and covariance entries), estimated as the sample sd of the R = 8 independent analyses
    (its relative error is about 1/sqrt(2 (R - 1)) = 27 %). The reference is their average (its
    own sd is se/sqrt(8) = 0.35 se). We require |UKF − ENKF| < 4 se: the UKF agrees with the
    ensemble to within the ensemble's own sampling accuracy at N = 1e5. (Measured: the UT's own
    error against a 120 x 120 Gauss-Hermite quadrature of the exact moments is < 1.5 se here;
    at 8 m range, sd 3 m, it grows to ~4.5 se for alpha = 1, so the test does not go closer.)
    The EKF's linearisation is off by > 10 se: the comparison is not blind to the nonlinearity.
    Note that with beta = 2 a small alpha is not the EKF but the second-order filter (mean
    + ½ tr(∇²h P), and the Hessian's variance term is exact for a rank-one Hessian such as a
    2-D range), so alpha = 1e-3 matches too."""
    runs = enkf_range_runs
    se = runs.std(axis=0, ddof=1)
    ref = runs.mean(axis=0)
    u = _one_update(ukf.build(alpha=alpha, draw_initial=False))
    e = _one_update(ekf.build(draw_initial=False))
    dev_ukf = (u - ref) / se
    dev_ekf = (e - ref) / se
    print(
        f"alpha={alpha}: se {np.round(se, 5)}; (UKF-ENKF)/se {np.round(dev_ukf, 2)}; "
        f"(EKF-ENKF)/se {np.round(dev_ekf, 1)}"
    )
    assert np.all(np.abs(dev_ukf) < 4), dev_ukf
    assert np.max(np.abs(dev_ekf)) > 10, dev_ekf
    assert np.max(np.abs((u - e) / se)) > 10


# ----------------------------------------------------------------------------- long run
DT_CT = 0.1
BEACONS = np.array([[0.0, 0.0], [200.0, 0.0], [0.0, 200.0]])


def _turn_step(x, u):
    """Coordinated turn, x = [pN, pE, v, psi, omega], Euler step (nonlinear)."""
    pn, pe, v, psi, om = x[0], x[1], x[2], x[3], x[4]
    return jnp.stack(
        [
            pn + DT_CT * v * jnp.cos(psi),
            pe + DT_CT * v * jnp.sin(psi),
            v + DT_CT * u[0],
            psi + DT_CT * om,
            om * (1.0 - 0.05 * DT_CT) + DT_CT * u[1],
        ]
    )


def _control(x):
    """Truth feedback (the filter is told u): hold 10 m/s and circle the origin at ~150 m."""
    r = jnp.sqrt(x[0] ** 2 + x[1] ** 2)
    home = jnp.arctan2(-x[1], -x[0])
    psi_d = home + 0.5 * jnp.pi * (1.0 - jnp.clip((r - 150.0) / 150.0, -1.0, 1.0))
    err = jnp.arctan2(jnp.sin(psi_d - x[3]), jnp.cos(psi_d - x[3]))
    return jnp.stack([-0.05 * (x[2] - 10.0), 0.3 * err - x[4]])


def _ranges(x, aux):
    return jnp.sqrt(jnp.sum((x[:2] - aux) ** 2, axis=1))


@pytest.mark.parametrize("dtype,alpha", [(jnp.float64, 1e-3), (jnp.float32, 1.0)])
def test_covariance_stays_symmetric_psd_over_a_long_run(dtype, alpha):
    """1e5 steps (float64; 2e4 in float32, the engine's default) of one jitted scan: truth with
    process noise under feedback, UKF predict, range updates of the current state every 10
    steps and, by cloning, of the state 6 steps old (acquired every 4 steps, 2 slots; 1 in 7
    dropped with a NaN in its place). The augmented covariance stays exactly symmetric with
    eigenvalues >= -1e-9 (float64; -1e-4 in float32) of its largest (it is singular right after
    a clone), everything finite, and the filter consistent (mean NEES of the current block)."""
    n_steps = 100_000 if dtype == jnp.float64 else 20_000
    period, delay, n_slots, nx = 4, 6, 2, 5
    q = np.array([0.05, 0.05, 0.01, 1e-4, 1e-4])
    Q = jnp.asarray(np.diag(q), dtype)
    sig = jnp.full((3,), 2.0, dtype)
    aux = jnp.asarray(BEACONS, dtype)
    model = MeasModel(h=_ranges)
    est = ukf.build(alpha=alpha, draw_initial=False)
    x0 = jnp.asarray([100.0, 50.0, 10.0, 0.3, 0.02], dtype)
    P0 = jnp.asarray(np.diag([25.0, 25.0, 1.0, 0.01, 1e-3]), dtype)
    tol = 1e-9 if dtype == jnp.float64 else 1e-4
    kw, kv, kd = jax.random.split(jax.random.key(11), 3)
    W = jax.random.normal(kw, (n_steps, nx), dtype) * jnp.sqrt(jnp.asarray(q, dtype))
    V = jax.random.normal(kv, (n_steps, 2, 3), dtype) * sig  # current, delayed
    drop = jax.random.uniform(kd, (n_steps,)) < 1 / 7

    def body(carry, inp):
        xt, st, hist = carry
        k, w, v, dropped = inp
        u = _control(xt).astype(dtype)
        xt = _turn_step(xt, u) + w
        st = est.predict(st, u, _turn_step, Q)
        # the measurement acquired at k - delay arrives (against its clone), then the slot frees
        ka = k - delay
        arrive = (ka >= 0) & (ka % period == 0)
        slot_a = (ka // period) % n_slots
        za = jnp.where(dropped, jnp.nan, hist[slot_a])
        st, _ = est.update(st, model, za, sig, arrive & ~dropped, slot_a, None, aux)
        st = _where(arrive, est.release(st, slot_a), st)
        z = _ranges(xt, aux) + v[0]
        st, _ = est.update(st, model, z, sig, k % 10 == 0, None, None, aux)
        acq = k % period == 0
        slot = (k // period) % n_slots
        st = _where(acq, est.clone(st, slot), st)
        hist = jnp.where(acq, hist.at[slot].set(_ranges(xt, aux) + v[1]), hist)
        ev = jnp.linalg.eigvalsh(st.P)
        e = xt - st.x[:nx]
        nees = e @ jnp.linalg.solve(st.P[:nx, :nx], e)
        return (xt, st, hist), (jnp.max(jnp.abs(st.P - st.P.T)), ev[0] / ev[-1], nees)

    carry0 = (x0, est.init(None, x0, P0, n_slots), jnp.zeros((n_slots, 3), dtype))
    xs = (jnp.arange(n_steps), W, V, drop)
    asym, ratio, nees = map(np.asarray, jax.jit(lambda c: jax.lax.scan(body, c, xs)[1])(carry0))
    print(
        f"{jnp.dtype(dtype).name} alpha={alpha}: {n_steps} steps, max asym {asym.max():.1e}, "
        f"min eig/max eig {ratio.min():.1e}, mean NEES {nees.mean():.2f} (nx = {nx})"
    )
    assert asym.max() == 0.0
    assert ratio.min() > -tol
    assert np.all(np.isfinite(nees))
    # consistency sanity: a diverged or badly overconfident filter would be far off nx = 5
    assert 0.7 * nx < nees[1000:].mean() < 1.5 * nx


# ----------------------------------------------------------------------------- options
def test_options_defaults_and_registry():
    o = ukf.Options()
    assert (o.ukf_alpha, o.ukf_beta, o.ukf_kappa) == (
        1.0,
        2.0,
        0.0,
    )  # float32-safe default (ukf.py, Precision)
    fields = registry.option_fields()
    assert {"ukf_alpha", "ukf_beta", "ukf_kappa"} <= set(fields)
    assert all(
        fields[f][0] == "ukf" and fields[f][1].description for f in ("ukf_alpha", "ukf_beta")
    )
    est = registry.build("ukf", {"ukf_alpha": 0.5, "particles": 10})  # other kinds' keys ignored
    assert est.kind == "ukf" and est.ensemble_step is True
    st = est.init(jax.random.key(0), jnp.zeros(3), jnp.eye(3), 1)
    assert st.x.shape == (6,) and st.P.shape == (6, 6) and st.occupied.shape == (1,)
    assert np.any(np.asarray(st.x[:3]) != 0)  # drawn from N(x0, P0)


@pytest.mark.parametrize(
    "values,field",
    [
        ({"ukf_alpha": 0.0}, "ukf_alpha"),
        ({"ukf_alpha": -1e-3}, "ukf_alpha"),
        ({"ukf_alpha": 1.5}, "ukf_alpha"),
        ({"ukf_alpha": float("nan")}, "ukf_alpha"),
        ({"ukf_beta": -0.1}, "ukf_beta"),
        ({"ukf_kappa": -12.0}, "ukf_kappa"),  # nx + lambda = alpha^2 (12 + kappa) = 0
        ({"ukf_kappa": -20.0, "ukf_alpha": 1.0}, "ukf_kappa"),
        ({"ukf_alpha": 1.0, "ukf_beta": 0.0, "ukf_kappa": -1.0}, "ukf_kappa"),  # not PSD
        ({"ukf_gamma": 1.0}, "ukf_gamma"),
    ],
)
def test_bad_options_are_refused_naming_the_field(values, field):
    with pytest.raises(ValidationError) as err:
        ukf.Options(**values)
    assert err.value.errors()[0]["loc"] == (field,)
    if field != "ukf_gamma":  # other kinds' keys are ignored by the registry
        with pytest.raises(InputError) as err2:
            registry.make_options("ukf", values)
        assert err2.value.field == field
    over = {k.removeprefix("ukf_"): v for k, v in values.items()}
    if field != "ukf_gamma":
        with pytest.raises(InputError) as err3:
            ukf.build(**over)
        assert err3.value.field == field


def test_block_size_the_options_were_not_checked_for_is_refused_at_trace_time():
    est = ukf.build(alpha=1.0, kappa=-4.5, draw_initial=False)  # fine for nx = 12, not for nx = 4
    st = est.init(None, jnp.zeros(4), jnp.eye(4))
    with pytest.raises(InputError) as err:
        est.predict(st, jnp.zeros(2), linear_step, jnp.asarray(Q_CV))
    assert err.value.field == "ukf_kappa"
