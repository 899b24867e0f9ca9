"""The estimator interface on EVERY registered estimator propagated by an IMU (``process_input``;
today the INS, ``filter.kind = "ins"``), as ``tests/filters/test_every_estimator.py`` checks the
model-based ones against the closed-form Kalman filter (issue 30, item 3; issue 32, item 3).

The kinds are read from the registry at collection time: a new process-input estimator is tested
by being registered. The truth is an independent NumPy error-state EKF (``ins_reference``: its
own mechanisation with SciPy rotations, F, G, Van Loan by ``scipy.linalg.expm``, Joseph update,
injection and reset, and stochastic cloning on the augmented error) on the same IMU samples and
measurements, the measurements going through the estimator as the engine's sensors give them:
a position fix as the paper's ``(x_N, x_E, h)`` (a linear selection, ``MeasModel(idx=...)``), a
NED velocity as a nonlinear ``h(x)`` of the paper's state (``V_T, alpha, beta`` and the Euler
angles), a delayed fix fused against a clone taken at its acquisition.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from ins_reference import NumpyEsEkf
from ins_truth import flight
from scipy.spatial.transform import Rotation

from urbannav.filters import registry
from urbannav.filters.interface import ProcessInput
from urbannav.filters.registry import ESTIMATORS
from urbannav.ins import filter as insf
from urbannav.ins import imu_errors
from urbannav.ins import mechanisation as me
from urbannav.ins.imu_catalogue import resolve_imu
from urbannav.measurement import MeasModel
from urbannav.vehicle.specific_force import ground_velocity_ned

KINDS = [k for k in sorted(ESTIMATORS) if registry.build(k).process_input]
DT = 0.01
PART = "adis16465-1"
GPS_SIGMA = 2.5
R_VEL = np.array([[0.04, 0.01, 0.0], [0.01, 0.04, 0.0], [0.0, 0.0, 0.09]])
POS = MeasModel(idx=(0, 1, 2))  # x_N, x_E, h of the paper's state
VEL = MeasModel(h=lambda x, aux: ground_velocity_ned(x))  # NED velocity from V_T, alpha, ...
SECONDS = 20.0
EVERY = 50  # a fix every 0.5 s
DELAY = 20  # the delayed fix arrives 0.2 s after its acquisition


def test_the_registry_has_a_process_input_estimator():
    """The suite runs over something: the INS is registered as one."""
    assert "ins" in KINDS


def _q(R: Rotation):
    q = R.as_quat()
    return q[..., [3, 0, 1, 2]]


def _R(q):
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


@functools.cache
def _data():
    """The spiral-dive truth (ins_truth.flight) at 100 Hz, the catalogue IMU's samples of it
    (scale and misalignment included: two implementations are compared, not the model), fixes
    and velocities with noise, the prior."""
    t, X, U, fb, wb = flight(SECONDS, DT)
    n = len(t)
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
    v = R.apply(v_b)
    spec = resolve_imu(part=PART)
    params = imu_errors.imu_params(spec, jnp.float64)
    fm, wm = imu_errors.simulate(params, jax.random.key(9), jnp.asarray(fb), jnp.asarray(wb), DT)
    rng = np.random.default_rng(4)
    z_pos = p + GPS_SIGMA * rng.standard_normal((n, 3))
    z_vel = v + rng.multivariate_normal(np.zeros(3), R_VEL, n)
    ba = np.square(spec.accel_turn_on_bias_mps2) + np.square(spec.accel_bias_instability_mps2)
    bg = np.square(spec.gyro_turn_on_bias_rps) + np.square(spec.gyro_bias_instability_rps)
    P0 = np.diag(np.concatenate([np.full(3, 9.0), np.full(3, 0.09), [1e-4, 1e-4, 9e-4], ba, bg]))
    d0 = np.array([2.0, -1.5, 1.0, 0.2, -0.1, 0.05])
    R0 = Rotation.from_rotvec([-0.008, 0.006, 0.02]) * R[0]
    return dict(
        spec=spec, params=params, fm=np.asarray(fm), wm=np.asarray(wm), z_pos=z_pos,
        z_vel=z_vel, P0=P0, p0=p[0] - d0[:3], v0=v[0] - d0[3:], R0=R0, p=p, n=n,
    )  # fmt: skip


def _start(est, d, n_slots):
    """The estimator's state at the reference's start: its own ``init`` (for the clone layout)
    with the current block set to the reference's nominal, covariance and first sample."""
    x0 = jnp.zeros(12).at[3].set(30.0)
    st = est.init(jax.random.key(0), x0, jnp.eye(12), n_slots)
    nav0 = me.NavState(jnp.asarray(d["p0"]), jnp.asarray(d["v0"]), jnp.asarray(_q(d["R0"])))
    core = insf.init(nav0, jnp.zeros(3), jnp.zeros(3), jnp.asarray(d["P0"]), d["fm"][0], d["wm"][0])
    P = jnp.zeros_like(st.core.P).at[:15, :15].set(core.P)
    psi0 = float(_R(np.asarray(nav0.q_nb)).as_euler("ZYX")[0])
    return st._replace(core=core._replace(P=P), psi_ref=jnp.asarray(psi0))


def _z_paper(z_ned):
    """A NED position as the paper's (x_N, x_E, h)."""
    return jnp.asarray([z_ned[0], z_ned[1], -z_ned[2]])


@functools.cache
def _runs(kind, delayed: bool):
    """The estimator and the reference over the flight: every ``EVERY`` samples a position fix
    (undelayed), or, with ``delayed``, a fix acquired then and fused ``DELAY`` samples later
    against its clone, and a velocity at every second epoch. Returns per epoch the
    estimator's and the reference's nominal, P and NIS."""
    d = _data()
    est = registry.build(kind)
    n_slots = 1 if delayed else 0
    st = _start(est, d, n_slots)
    ref = NumpyEsEkf(
        d["spec"], d["p0"], d["v0"], d["R0"], d["P0"], d["fm"][0], d["wm"][0], True, n_slots
    )
    exact_est = registry.build(kind, {"ins_discretisation": "van-loan"})

    @jax.jit
    def predict(s, f, w):
        z = jnp.concatenate([f, w])
        return exact_est.predict(s, None, inputs=ProcessInput(z, True, DT, d["params"]))

    update = jax.jit(exact_est.update, static_argnums=(1, 5))
    clone = jax.jit(exact_est.clone, static_argnums=1)
    release = jax.jit(exact_est.release, static_argnums=1)
    rows = []
    H = np.zeros((3, 15))
    H[:, 0:3] = np.eye(3)
    Hv = np.zeros((3, 15))
    Hv[:, 3:6] = np.eye(3)

    def snap():
        return (ref.p.copy(), ref.v.copy(), ref.R, ref.ba.copy(), ref.bg.copy(), ref.P.copy())

    for k in range(1, d["n"]):
        st = predict(st, jnp.asarray(d["fm"][k]), jnp.asarray(d["wm"][k]))
        ref.predict(d["fm"][k], d["wm"][k], DT)
        if delayed and k % EVERY == 0:  # acquisition: clone
            st = clone(st, 0)
            ref.clone(0)
        if delayed and k % EVERY == DELAY // 2 and k > EVERY:  # a velocity while a clone waits
            st, _ = update(st, VEL, d["z_vel"][k], jnp.asarray(R_VEL), True, None)
            ref.update(d["z_vel"][k], ref.v, Hv, R_VEL)
        if delayed and k % EVERY == DELAY and k > DELAY:  # arrival of the fix taken DELAY ago
            z = d["z_pos"][k - DELAY]
            st, info = update(st, POS, _z_paper(z), jnp.full(3, GPS_SIGMA), True, 0)
            st = release(st, 0)
            nis_ref = ref.update(z, ref.clones[0][0], H, GPS_SIGMA**2 * np.eye(3), block=1)[1]
            ref.release(0)
            rows.append((st, float(info.nis), nis_ref, snap(), k))
        if not delayed and k % EVERY == 0:
            z = d["z_pos"][k]
            st, info = update(st, POS, _z_paper(z), jnp.full(3, GPS_SIGMA), True, None)
            nis_ref = ref.update(z, ref.p, H, GPS_SIGMA**2 * np.eye(3))[1]
            vel = ()
            if (k // EVERY) % 2 == 1:
                st, iv = update(st, VEL, d["z_vel"][k], jnp.asarray(R_VEL), True, None)
                vel = (float(iv.nis), ref.update(d["z_vel"][k], ref.v, Hv, R_VEL)[1])
            rows.append((st, float(info.nis), nis_ref, snap(), k, *vel))
    return rows, d


@pytest.mark.parametrize("delayed", [False, True], ids=["undelayed", "cloned"])
@pytest.mark.parametrize("kind", KINDS)
def test_equals_an_independent_numpy_error_state_ekf(kind, delayed):
    """Same IMU samples and fixes (a position fix as the paper's ``x_N, x_E, h`` every 0.5 s;
    undelayed with a NED velocity through ``h(x)`` at every second fix, or delayed by 0.2 s and
    fused against the clone taken at its acquisition, a velocity fused while the clone waits): nominal state, augmented covariance and
    NIS agree with the NumPy reference at every fusion of 20 s to 1e-7 of each quantity's scale
    (p: 1 km, v: 50 m/s, biases and P: the reference's sigmas), and the estimate follows the
    truth (within 10 m)."""
    rows, d = _runs(kind, delayed)
    assert len(rows) >= 30
    worst = {}
    for st, nis, nis_ref, (p, v, R, ba, bg, P), _, *vel in rows:
        nom = st.core.nominal
        sd = np.sqrt(np.diag(P))
        live = sd > 0
        errs = {
            "p": np.max(np.abs(np.asarray(nom.nav.p_n) - p)) / 1e3,
            "v": np.max(np.abs(np.asarray(nom.nav.v_n) - v)) / 50.0,
            "q": (R * _R(np.asarray(nom.nav.q_nb)).inv()).magnitude(),
            "b_a": np.max(np.abs(np.asarray(nom.b_a) - ba) / sd[9:12]),
            "b_g": np.max(np.abs(np.asarray(nom.b_g) - bg) / sd[12:15]),
            "P": np.max(
                np.abs(np.asarray(st.core.P) - P)[np.ix_(live, live)] / np.outer(sd[live], sd[live])
            ),
            "nis": abs(nis - nis_ref),
        }
        if vel:
            errs["nis_v"] = abs(vel[0] - vel[1])
        for k_, e in errs.items():
            worst[k_] = max(worst.get(k_, 0.0), float(e))
    assert max(worst.values()) < 1e-7, (kind, delayed, worst)
    st, k_last = rows[-1][0], rows[-1][4]
    assert np.abs(np.asarray(st.core.nominal.nav.p_n) - d["p"][k_last]).max() < 10.0


@pytest.mark.parametrize("kind", KINDS)
def test_covariance_symmetric_psd_and_invalid_inputs_hold(kind):
    """Over 2000 IMU steps with a fix every 50 (jit, scan): the paper covariance of ``mean_cov``
    and the error covariance stay symmetric and positive semi-definite; a step whose sample is
    not valid changes nothing; an update with ``valid = False`` changes nothing and reports NaN;
    ``mean_std`` is the mean and root variance of ``mean_cov``."""
    d = _data()
    est = registry.build(kind)
    st0 = _start(est, d, 1)
    n = 2000
    z = jnp.concatenate([jnp.asarray(d["fm"][1 : n + 1]), jnp.asarray(d["wm"][1 : n + 1])], 1)
    zp = jnp.asarray(d["z_pos"][1 : n + 1])

    def body(s, xs):
        k, zk, zpk = xs
        s = est.predict(s, None, inputs=ProcessInput(zk, True, DT, d["params"]))
        s, _ = est.update(s, POS, _z_paper(zpk), jnp.full(3, GPS_SIGMA), k % 50 == 0, None)
        x, P = est.mean_cov(s)
        return s, (P, s.core.P)

    _, (Px, Pe) = jax.jit(lambda s: jax.lax.scan(body, s, (jnp.arange(n), z, zp)))(st0)
    Px, Pe = np.asarray(Px), np.asarray(Pe)
    for A in (Px, Pe):
        np.testing.assert_array_equal(A, np.swapaxes(A, 1, 2))
        lam = np.linalg.eigvalsh(A)
        assert lam.min() > -1e-9 * np.abs(lam).max(), lam.min()
    held = est.predict(st0, None, inputs=ProcessInput(z[0], False, DT, d["params"]))
    for a, b in zip(jax.tree.leaves(held), jax.tree.leaves(st0), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    out, info = est.update(st0, POS, _z_paper(zp[0]), jnp.full(3, GPS_SIGMA), False, None)
    for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(st0), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.isnan(np.asarray(info.nis)) and np.isnan(np.asarray(info.innovation)).all()
    xm, sd = est.mean_std(st0)
    x2, P2 = est.mean_cov(st0)
    np.testing.assert_array_equal(np.asarray(xm), np.asarray(x2))
    np.testing.assert_allclose(np.asarray(sd) ** 2, np.diag(np.asarray(P2)), rtol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_mean_cov_is_the_paper_state_of_the_nominal(kind):
    """``mean_cov``'s mean against the paper's state computed here from the nominal with SciPy
    (position, airspeed, angle of attack and sideslip of the body velocity, 3-2-1 Euler angles,
    bias-corrected rates), and its covariance against central differences of that map applied
    to the error covariance (``J P J^T`` with ``J`` by finite differences, step 1e-6)."""
    d = _data()
    est = registry.build(kind)
    st = _start(est, d, 0)
    st = st._replace(core=st.core._replace(nominal=st.core.nominal._replace(
        b_g=jnp.asarray([1e-3, -2e-3, 5e-4]))))  # fmt: skip
    x, P = est.mean_cov(st)
    nom = st.core.nominal

    def paper(dx):
        p = np.asarray(nom.nav.p_n) + dx[0:3]
        v = np.asarray(nom.nav.v_n) + dx[3:6]
        R = Rotation.from_rotvec(dx[6:9]) * _R(np.asarray(nom.nav.q_nb))
        bg = np.asarray(nom.b_g) + dx[12:15]
        vb = R.inv().apply(v)
        V = np.linalg.norm(vb)
        psi, th, ph = R.as_euler("ZYX")
        rates = np.asarray(st.core.w_prev_b) - bg
        return np.concatenate(
            [[p[0], p[1], -p[2], V, np.arctan2(vb[2], vb[0]), np.arcsin(vb[1] / V), ph, th, psi],
             rates]
        )  # fmt: skip

    np.testing.assert_allclose(np.asarray(x), paper(np.zeros(15)), rtol=0, atol=1e-9)
    h = 1e-6
    J = np.stack([(paper(h * e) - paper(-h * e)) / (2 * h) for e in np.eye(15)], axis=1)
    ref = J @ np.asarray(st.core.P)[:15, :15] @ J.T
    ref[9:12, 9:12] += np.diag(np.asarray(st.rate_var))
    scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
    assert np.max(np.abs(np.asarray(P) - ref) / scale) < 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_registry_entry_builds_a_process_input_estimator_of_its_kind(kind):
    est = registry.build(kind)
    assert est.kind == kind and est.process_input and est.members == 0
    with pytest.raises(ValueError, match="ProcessInput"):
        est.predict(est.init(jax.random.key(0), jnp.zeros(12).at[3].set(30.0), jnp.eye(12)), None)
