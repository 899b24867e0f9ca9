"""The estimator interface (:mod:`urbannav.filters.interface`) on EVERY registered estimator.

The kinds are read from the registry at collection time, so an estimator is tested here by
being registered (one that is propagated by an IMU instead of a process model, ``process_input``,
by tests/ins/test_every_process_input_estimator.py). The truth is derived in the test, in NumPy, from first principles: the
closed-form Kalman filter of the linear-Gaussian constant-velocity model of ``filters_testkit``
(``x_{k+1} = A x_k + B u_k + w``, ``w ~ N(0, Q)``; ``z = H x + v``, ``v ~ N(0, diag(σ²))``), and
for a delayed measurement the closed-form KF of the state augmented with the copies taken at
acquisition (stochastic cloning: ``x_a = x_c`` at acquisition, held while ``x_c`` is propagated,
``z = H x_a + v`` fused at arrival; Roumeliotis & Burdick 2002, Sec. III.E).

Tolerances. An estimator that carries a mean and a covariance (``Estimator.members == 0``: EKF,
UKF) is exact on a linear-Gaussian system: one run, 1e-9 in float64. An ensemble of ``M``
members runs ``R = N_SEEDS`` times independently, each compared with the KF started from its
own initial sample moments; per step and per entry of the mean and the covariance, the errors
``d_r`` of the ``R`` runs must be

* unbiased: ``|mean(d)| < T_MAX sd(d) / sqrt(R)`` (Student t, 15 degrees of freedom:
  ``P(|t| > 6) = 2.4e-5`` per entry, under 1 % over the ~300 entries of a test). The ENKF's
  known ``O(1/M)`` covariance bias (measured: about ``-25 P / M``) is ~1 t here;
* of the size of an ``M``-member sample: ``sd(d) < SPREAD_MAX`` standard errors,
  ``sqrt(P_ii / M)`` for the mean, ``sqrt((P_ii P_jj + P_ij²) / (M - 1))`` for the covariance
  (Gaussian sample covariance), ``P`` the KF's. The sampled gain's error times the innovation
  adds to the mean's (measured: up to 5.5 SE for the mean, 1.6 for the covariance).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from filters_testkit import A_CV, B_CV, Q_CV, linear_step, simulate_linear

from urbannav.filters import registry
from urbannav.filters.registry import ESTIMATORS
from urbannav.measurement import MeasModel

#: the estimators that fly a process model (``predict`` with ``step_fn``); those propagated by
#: an IMU (``process_input``, the INS) have their own shared suite against an independent NumPy
#: error-state EKF: tests/ins/test_every_process_input_estimator.py
KINDS = [k for k in sorted(ESTIMATORS) if not registry.build(k).process_input]
#: ensemble size for the ensemble estimators (a kind not named in OPTIONS runs its defaults)
M_ENSEMBLE = 4000
OPTIONS: dict[str, dict] = {"enkf": {"particles": M_ENSEMBLE}}
N_SEEDS = 16
TIGHT = 1e-9
T_MAX = 6.0
SPREAD_MAX = 10.0

NX = 4
X0 = np.array([0.0, 0.0, 2.0, 1.0])
P0 = np.diag([1.0, 1.0, 0.5, 0.5])
SIG_POS = np.array([0.4, 0.5])
SIG_VEL = np.array([0.3, 0.3])
#: the general (non-selection) H of the ``h`` form, fused through ``h(x, aux) = aux @ x``
H_POS_GEN = np.array([[1.0, 0.0, 0.3, 0.0], [0.5, 1.0, 0.0, 0.2]])
H_VEL_GEN = np.array([[0.0, 0.0, 1.0, 0.4], [0.0, 0.1, -0.3, 1.0]])


def _build(kind):
    return registry.build(kind, OPTIONS.get(kind))


def _linear_h(x, aux):
    """``h(x, aux) = aux x``: a linear measurement through the nonlinear (``h``) path."""
    return aux @ x


def _models(form):
    """``[(model, H (2, 4), aux)]`` for the position and the velocity sensor."""
    if form == "idx":
        return [(MeasModel(idx=(0, 1)), np.eye(NX)[[0, 1]], None)] + [
            (MeasModel(idx=(2, 3)), np.eye(NX)[[2, 3]], None)
        ]
    return [
        (MeasModel(h=_linear_h), H_POS_GEN, jnp.asarray(H_POS_GEN)),
        (MeasModel(h=_linear_h), H_VEL_GEN, jnp.asarray(H_VEL_GEN)),
    ]


# ----------------------------------------------------------------------------- the reference
def _ref_predict(x, P, u):
    """Augmented KF predict: ``x_c <- A x_c + B u``, clones held; ``P <- F P Fᵀ + blkdiag(Q, 0)``."""
    n = len(x)
    F = np.eye(n)
    F[:NX, :NX] = A_CV
    Qa = np.zeros((n, n))
    Qa[:NX, :NX] = Q_CV
    x = F @ x
    x[:NX] += B_CV @ u
    return x, F @ P @ F.T + Qa


def _ref_update(x, P, H, z, sig, block=0):
    """KF update with ``z = H x_b + v`` on block ``b`` (0: current, 1 + s: clone slot s)."""
    n = len(x)
    Ha = np.zeros((H.shape[0], n))
    Ha[:, NX * block : NX * (block + 1)] = H
    R = np.diag(sig**2)
    S = Ha @ P @ Ha.T + R
    K = P @ Ha.T @ np.linalg.inv(S)
    x = x + K @ (z - Ha @ x)
    IKH = np.eye(n) - K @ Ha
    return x, IKH @ P @ IKH.T + K @ R @ K.T


def _ref_clone(x, P, slot):
    """``x_s <- x_c``: the linear map ``T`` that copies the current block into slot ``s``."""
    n = len(x)
    T = np.eye(n)
    rows = slice(NX * (1 + slot), NX * (2 + slot))
    T[rows] = 0.0
    T[rows, :NX] = np.eye(NX)
    return T @ x, T @ P @ T.T


def _check(est, X, P, X_ref, P_ref, what):
    """Estimates ``X (R, n, nx)``, ``P (R, n, nx, nx)`` of ``R`` independent runs against their
    references (module docstring); returns a one-line summary."""
    X, P = np.asarray(X), np.asarray(P)
    if est.members == 0:
        np.testing.assert_allclose(X, X_ref, rtol=0, atol=TIGHT, err_msg=f"{what}: mean")
        np.testing.assert_allclose(P, P_ref, rtol=0, atol=TIGHT, err_msg=f"{what}: covariance")
        return f"max |dx| {np.abs(X - X_ref).max():.1e}, |dP| {np.abs(P - P_ref).max():.1e}"
    R, M = X.shape[0], est.members
    v = np.diagonal(P_ref, axis1=-2, axis2=-1).mean(0)  # (n, nx) variances
    se_x = np.sqrt(v / M)
    se_P = np.sqrt((v[:, :, None] * v[:, None, :] + P_ref.mean(0) ** 2) / (M - 1))
    out = []
    for name, d, se in (("mean", X - X_ref, se_x), ("covariance", P - P_ref, se_P)):
        sd = d.std(0, ddof=1)
        t = np.abs(d.mean(0)) / (sd / np.sqrt(R))
        spread = sd / se
        assert t.max() < T_MAX, f"{what}: {name} biased, |t| {t.max():.2f} (R = {R})"
        assert spread.max() < SPREAD_MAX, f"{what}: {name} spread {spread.max():.2f} SE"
        out.append(f"{name} |t| <= {t.max():.2f}, spread <= {spread.max():.2f} SE")
    return "; ".join(out)


def _data(n, seed=0):
    """Controls ``(n, 2)``, truth ``(n + 1, 4)`` and both sensors' measurements ``(n, 2)``."""
    rng = np.random.default_rng(seed)
    us = 0.2 * rng.standard_normal((n, 2))
    xs = simulate_linear(rng, X0, n, us)
    return us, xs, rng


# ----------------------------------------------------------------------------- (a) Q forms
@pytest.mark.parametrize("kind", KINDS)
def test_diagonal_and_matrix_Q_give_the_same_predict(kind):
    """``Q (nx, nx)`` and its diagonal ``(nx,)`` (interface: both allowed), closed over and
    traced, give the same mean and covariance after predict, with a live clone (the
    cross-covariance path); for a mean-covariance estimator it is ``A P0 Aᵀ + Q`` exactly."""
    est = _build(kind)
    u = jnp.array([0.3, -0.1])
    st = est.clone(est.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0), 1), 0)
    key = jax.random.key(1)
    q = np.diag(Q_CV)
    traced = jax.jit(lambda st, Q: est.mean_cov(est.predict(st, u, linear_step, Q, key)))
    forms = {
        "1-D": est.mean_cov(est.predict(st, u, linear_step, jnp.asarray(q), key)),
        "2-D": est.mean_cov(est.predict(st, u, linear_step, jnp.asarray(Q_CV), key)),
        "1-D traced": traced(st, jnp.asarray(q)),
        "2-D traced": traced(st, jnp.asarray(Q_CV)),
    }
    x2, P2 = map(np.asarray, forms["2-D"])
    for name, (x, P) in forms.items():
        np.testing.assert_allclose(x, x2, rtol=0, atol=1e-12, err_msg=f"mean, Q {name}")
        np.testing.assert_allclose(P, P2, rtol=0, atol=1e-12, err_msg=f"covariance, Q {name}")
    if est.members == 0:
        xs0, _ = est.mean_cov(st)
        np.testing.assert_allclose(x2, A_CV @ np.asarray(xs0) + B_CV @ np.asarray(u), atol=1e-14)
        np.testing.assert_allclose(P2, A_CV @ P0 @ A_CV.T + Q_CV, rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------- (b) the KF
def _seeds(est, key):
    """One run for a mean-covariance estimator, ``N_SEEDS`` independent ones for an ensemble."""
    return jax.random.split(key, 1 if est.members == 0 else N_SEEDS)


@pytest.mark.parametrize("form", ["idx", "h"])
@pytest.mark.parametrize("kind", KINDS)
def test_equals_closed_form_kalman_filter(kind, form):
    """20 steps of predict (diagonal Q), a position fix every other step (NaN and
    ``valid=False`` between) and a velocity fix every step, through the linear selection
    (``idx``) or ``h(x, aux) = aux x`` with a general ``H`` passed as ``aux``: mean and
    covariance after every step equal the closed-form KF's (started from the prior the
    estimator holds after ``init``)."""
    n = 20
    est = _build(kind)
    (mp, Hp, ap), (mv, Hv, av) = _models(form)
    us, xs, rng = _data(n, seed=1)
    zp = xs[1:] @ Hp.T + SIG_POS * rng.standard_normal((n, 2))
    zv = xs[1:] @ Hv.T + SIG_VEL * rng.standard_normal((n, 2))
    vp = np.arange(1, n + 1) % 2 == 0
    zp[~vp] = np.nan  # an invalid measurement may carry NaN
    inputs = (jnp.asarray(us), jnp.asarray(zp), jnp.asarray(vp), jnp.asarray(zv))

    def body(st, inp):
        u, z1, v1, z2, kk = inp
        k0, k1, k2 = jax.random.split(kk, 3)
        st = est.predict(st, u, linear_step, jnp.asarray(np.diag(Q_CV)), k0)
        st, i1 = est.update(st, mp, z1, jnp.asarray(SIG_POS), v1, None, k1, ap)
        st, i2 = est.update(st, mv, z2, jnp.asarray(SIG_VEL), True, None, k2, av)
        return st, (est.mean_cov(st), i1.nis, i2.nis)

    def run(key):
        k0, k1 = jax.random.split(key)
        st0 = est.init(k0, jnp.asarray(X0), jnp.asarray(P0), 0)
        return est.mean_cov(st0), jax.lax.scan(body, st0, (*inputs, jax.random.split(k1, n)))[1]

    (x0, P0s), ((X, PP), nis1, nis2) = jax.jit(jax.vmap(run))(_seeds(est, jax.random.key(2)))
    if est.members == 0:  # init holds the prior covariance itself
        np.testing.assert_array_equal(P0s[0], P0)
    Xr, Pr = np.zeros(X.shape), np.zeros(PP.shape)
    for r in range(X.shape[0]):
        x, P = np.asarray(x0[r]), np.asarray(P0s[r])
        for k in range(n):
            x, P = _ref_predict(x, P, us[k])
            if vp[k]:
                x, P = _ref_update(x, P, Hp, zp[k], SIG_POS)
            Xr[r, k], Pr[r, k] = _ref_update(x, P, Hv, zv[k], SIG_VEL)
            x, P = Xr[r, k], Pr[r, k]
    summary = _check(est, X, PP, Xr, Pr, f"{kind} ({form})")
    assert np.all(np.isnan(np.asarray(nis1)[:, ~vp]))
    assert np.all(np.isfinite(np.asarray(nis1)[:, vp])) and np.all(np.isfinite(np.asarray(nis2)))
    print(f"{kind} ({form}): {summary}")


# ----------------------------------------------------------------------------- (c) delayed
#: (acquisition step, slot, arrival step) of the delayed position fixes: two in flight at once
DELAYED = ((3, 0, 6), (5, 1, 10), (8, 0, 11))
N_DELAYED = 13


def _ref_delayed(x0, P0s, us, zv, zd, Hv, Hp, with_delayed=True):
    """Current block ``(n, nx)``, ``(n, nx, nx)`` of the KF augmented with two clone slots."""
    x = np.concatenate([x0, np.zeros(2 * NX)])
    P = np.zeros((3 * NX, 3 * NX))
    P[:NX, :NX] = P0s
    X, PP = [], []
    for k in range(1, N_DELAYED + 1):
        x, P = _ref_predict(x, P, us[k - 1])
        x, P = _ref_update(x, P, Hv, zv[k - 1], SIG_VEL)
        for ka, s, kr in DELAYED:
            if k == kr and with_delayed:
                x, P = _ref_update(x, P, Hp, zd[ka], SIG_POS, block=1 + s)
        for ka, s, _ in DELAYED:
            if k == ka:
                x, P = _ref_clone(x, P, s)
        X.append(x[:NX])
        PP.append(P[:NX, :NX])
    return np.array(X), np.array(PP)


def _where(c, a, b):
    return jax.tree.map(lambda u, v: jnp.where(c, u, v), a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_delayed_measurement_by_cloning_equals_augmented_kf(kind):
    """Clone at acquisition (``clone(state, slot)``), a velocity fix every step, the position
    fix acquired then fused after ``d`` predicts (``update(..., slot=slot)``), then
    ``release``, in one scan as the engine does (traced slot index, masked clone and release):
    the current block after every step equals the closed-form KF of the state augmented with
    the copies (two slots, both live at once; slot 0 reused); ``occupied`` marks the live
    slots."""
    n = N_DELAYED
    est = _build(kind)
    (mp, Hp, _), (mv, Hv, av) = _models("idx")
    us, xs, rng = _data(n, seed=2)
    zv = xs[1:] @ Hv.T + SIG_VEL * rng.standard_normal((n, 2))
    zd = {ka: xs[ka] @ Hp.T + SIG_POS * rng.standard_normal(2) for ka, _, _ in DELAYED}
    arrive, slot_arr, z_arr = np.zeros(n, bool), np.zeros(n, np.int32), np.full((n, 2), np.nan)
    acq, slot_acq = np.zeros(n, bool), np.zeros(n, np.int32)
    for ka, s, kr in DELAYED:
        arrive[kr - 1], slot_arr[kr - 1], z_arr[kr - 1] = True, s, zd[ka]
        acq[ka - 1], slot_acq[ka - 1] = True, s
    inputs = tuple(map(jnp.asarray, (us, zv, arrive, slot_arr, z_arr, acq, slot_acq)))

    def body(st, inp):
        u, z1, arr, s_arr, z2, aq, s_aq, kk = inp
        k0, k1, k2 = jax.random.split(kk, 3)
        st = est.predict(st, u, linear_step, jnp.asarray(Q_CV), k0)
        st, _ = est.update(st, mv, z1, jnp.asarray(SIG_VEL), True, None, k1, av)
        st, _ = est.update(st, mp, z2, jnp.asarray(SIG_POS), arr, s_arr, k2)
        st = _where(arr, est.release(st, s_arr), st)
        st = _where(aq, est.clone(st, s_aq), st)
        return st, (est.mean_cov(st), est.occupied(st))

    def run(key):
        k0, k1 = jax.random.split(key)
        st0 = est.init(k0, jnp.asarray(X0), jnp.asarray(P0), 2)
        return est.mean_cov(st0), jax.lax.scan(body, st0, (*inputs, jax.random.split(k1, n)))[1]

    (x0, P0s), ((X, PP), occ) = jax.jit(jax.vmap(run))(_seeds(est, jax.random.key(4)))
    refs = [
        _ref_delayed(np.asarray(x0[r]), np.asarray(P0s[r]), us, zv, zd, Hv, Hp)
        for r in range(X.shape[0])
    ]
    Xr, Pr = np.array([a for a, _ in refs]), np.array([b for _, b in refs])
    summary = _check(est, X, PP, Xr, Pr, kind)
    live = [
        [any(ka <= k < kr and s == sl for ka, s, kr in DELAYED) for sl in range(2)]
        for k in range(1, n + 1)
    ]
    np.testing.assert_array_equal(np.asarray(occ), np.broadcast_to(live, occ.shape))
    # the delayed fixes matter: the KF without them differs by far more than the tolerance
    xn, _ = _ref_delayed(np.asarray(x0[0]), np.asarray(P0s[0]), us, zv, zd, Hv, Hp, False)
    assert np.abs(xn - Xr[0]).max() > 0.05
    print(f"{kind}: {summary}")


@pytest.mark.parametrize("kind", KINDS)
def test_slot_as_python_int_and_as_traced_integer_agree(kind):
    """``slot`` of clone, update and release: a static Python int and a traced integer give
    the same state (same keys)."""
    est = _build(kind)
    (mp, _, _), _ = _models("idx")
    st = est.init(jax.random.key(12), jnp.asarray(X0), jnp.asarray(P0), 2)
    u, z, sig = jnp.array([0.2, 0.1]), jnp.array([0.3, -0.2]), jnp.asarray(SIG_POS)

    def seq(st, slot):
        st = est.clone(st, slot)
        st = est.predict(st, u, linear_step, jnp.asarray(Q_CV), jax.random.key(13))
        st, info = est.update(st, mp, z, sig, True, slot, jax.random.key(14))
        return est.release(st, slot), est.mean_cov(st), info.nis

    static = jax.jit(lambda st: seq(st, 1))(st)
    traced = jax.jit(seq)(st, jnp.int32(1))
    for a, b in zip(jax.tree.leaves(static), jax.tree.leaves(traced), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
    assert np.isfinite(static[2]) and not bool(est.occupied(static[0])[1])


# ----------------------------------------------------------------------------- (d) long run
@pytest.mark.parametrize("kind", KINDS)
def test_covariance_stays_symmetric_psd_over_many_steps(kind):
    """1000 steps of one scan: predict (diagonal Q), velocity fix every step, position fix
    every 9 steps, and a position fix acquired every 5 steps fused 7 steps late through
    cloning (2 slots, traced slot index): the current block's covariance stays exactly
    symmetric and positive definite, and bounded."""
    n, period, delay = 1000, 5, 7
    est = _build(kind)
    (mp, _, _), (mv, _, _) = _models("idx")
    kz = jax.random.key(6)

    def body(st, k):
        kk = jax.random.split(jax.random.fold_in(kz, k), 5)
        st = est.predict(st, jnp.zeros(2), linear_step, jnp.asarray(np.diag(Q_CV)), kk[0])
        z = jax.random.normal(kk[1], (2,))
        st, _ = est.update(st, mv, 0.3 * z, jnp.asarray(SIG_VEL), True, None, kk[2])
        st, _ = est.update(st, mp, z, jnp.asarray(SIG_POS), k % 9 == 0, None, kk[3])
        ka = k - delay
        arrive = (ka > 0) & (ka % period == 0)
        slot_a = (ka // period) % 2
        st, _ = est.update(st, mp, -z, jnp.asarray(SIG_POS), arrive, slot_a, kk[4])
        st = _where(arrive, est.release(st, slot_a), st)
        st = _where(k % period == 0, est.clone(st, (k // period) % 2), st)
        _, P = est.mean_cov(st)
        ev = jnp.linalg.eigvalsh(P)
        return st, (jnp.max(jnp.abs(P - P.T)), ev[0], ev[-1])

    st0 = est.init(jax.random.key(7), jnp.asarray(X0), jnp.asarray(P0), 2)
    ks = jnp.arange(1, n + 1)
    asym, lo, hi = map(np.asarray, jax.jit(lambda s: jax.lax.scan(body, s, ks)[1])(st0))
    print(f"{kind}: max asym {asym.max():.1e}, min eig {lo.min():.2e}, max eig {hi.max():.2e}")
    assert asym.max() == 0.0
    assert lo.min() > 0.0
    assert hi[-1] < 2 * hi[n // 2] and np.all(np.isfinite(hi))


# ----------------------------------------------------------------------------- other forms
@pytest.mark.parametrize("kind", KINDS)
def test_invalid_update_changes_nothing_and_reports_nan(kind):
    """``valid`` False (Python bool and traced) with NaN ``z`` and ``sigma``, on the current
    block, a live clone (int slot) and an empty slot (traced), through ``idx`` and ``h``: the
    state comes back unchanged, the innovation and the NIS are NaN."""
    est = _build(kind)
    st = est.clone(est.init(jax.random.key(8), jnp.asarray(X0), jnp.asarray(P0), 2), 0)
    nan2 = jnp.full((2,), jnp.nan)
    key = jax.random.key(9)
    for form in ("idx", "h"):
        (model, _, aux), _ = _models(form)

        def all_forms(st, slot1, false, model=model, aux=aux):
            cases = [(None, False), (0, False), (slot1, False), (None, false), (slot1, false)]
            return [est.update(st, model, nan2, nan2, v, s, key, aux) for s, v in cases]

        for case, (out, info) in enumerate(jax.jit(all_forms)(st, jnp.int32(1), False)):
            for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(st), strict=True):
                np.testing.assert_array_equal(a, b, err_msg=f"{form}, case {case}")
            assert np.all(np.isnan(info.innovation)) and np.isnan(info.nis)


@pytest.mark.parametrize("kind", KINDS)
def test_mean_std_is_the_mean_and_root_variance_of_mean_cov(kind):
    est = _build(kind)
    st = est.init(jax.random.key(10), jnp.asarray(X0), jnp.asarray(P0), 1)
    st = est.predict(st, jnp.zeros(2), linear_step, jnp.asarray(Q_CV), jax.random.key(11))
    x, P = est.mean_cov(st)
    xm, sd = est.mean_std(st)
    assert x.shape == (NX,) and P.shape == (NX, NX) and sd.shape == (NX,)
    np.testing.assert_allclose(xm, x, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sd, np.sqrt(np.diag(np.asarray(P))), rtol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_covariances_of_another_shape_are_refused(kind):
    """``P0`` must be ``(nx, nx)`` (a diagonal ``(nx,)`` was broadcast into every row of the
    EKF's and UKF's covariance without ``draw_initial``); ``Q`` ``(nx, nx)`` or ``(nx,)``."""
    est = _build(kind)
    with pytest.raises(ValueError, match="P0"):
        est.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(np.diag(P0)), 0)
    st = est.init(jax.random.key(0), jnp.asarray(X0), jnp.asarray(P0), 0)
    for Q in (np.ones(NX + 1), np.eye(NX - 1)):
        with pytest.raises(ValueError, match="process noise"):
            est.predict(st, jnp.zeros(2), linear_step, jnp.asarray(Q), jax.random.key(1))


@pytest.mark.parametrize("kind", KINDS)
def test_registry_entry_builds_an_estimator_of_its_kind(kind):
    """Every registry entry builds an instance of the one base class, named by its key, whose
    abstract methods are all implemented (``abc`` refuses to instantiate one that is not)."""
    from urbannav.filters.interface import Estimator

    est = registry.build(kind)
    assert isinstance(est, Estimator) and est.kind == kind
    assert not getattr(type(est), "__abstractmethods__", frozenset())
    assert isinstance(est.members, int) and isinstance(est.ensemble_step, bool)
