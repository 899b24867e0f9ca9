"""The ``gnss_velocity`` sensor type (issue 32 item 2): NED ground velocity from Doppler range
rates over the city's sky.

References derived here: the satellites' geometry from the bound orbits (``sat_local``) and
elevations by hand (above every roof every satellite above the mask is in line of sight), the
WLS covariance ``sigma^2 (G^T G)^-1`` with rows ``[-u_N, -u_E, u_U, 1]``, the ground velocity
from a direction-cosine matrix written out here, central finite differences for the Jacobian
and for the rate of the NLOS excess path.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.cli.main import main
from urbannav.config import scenario_from_dict
from urbannav.gnss.orbits import sat_local
from urbannav.gnss.site import site_for
from urbannav.gnss.visibility import receiver_visibility
from urbannav.sensors import acquisition as sa
from urbannav.sensors import stage
from urbannav.sensors.noise_params import noise_params
from urbannav.sensors.suite import build_suite
from urbannav.sim.closed_loop import environment
from urbannav.sim.world import build_city
from urbannav.wind import ground as air_ground

F64 = jnp.float64
K = 500  # acquisition step (t = 5 s)
N = 2000
SIGMA = 0.05  # the catalogue's range-rate 1-sigma (m/s)
#: above every roof of the high canyon (ALT-1): every satellite above the mask in sight
X_SKY = [160.0, 0.0, 120.0, 30.0, 0.05, -0.02, 0.1, 0.05, 0.3, 0.01, -0.02, 0.03]
#: in the street below the roofs, heading north-east across it: NLOS reflections
X_STREET = [75.0, 0.0, 40.0, 30.0, 0.05, -0.02, 0.1, 0.05, 0.8, 0.01, -0.02, 0.03]
WIND = [2.0, -5.0, 0.5]
_C: dict = {}


def _setup():
    if not _C:
        s = scenario_from_dict({
            "city": {"preset": "high-canyon"}, "guidance": {"alt_m": 40.0},
            "sensors": {"v": {"type": "gnss_velocity"},
                        "vr": {"type": "gnss_velocity", "nlos": "reflect"}},
        })  # fmt: skip
        city = build_city(s)
        _C["city"] = city
        _C["suite"] = build_suite(s.sensors, s.montecarlo.dt_s, city=city, site=site_for(s, city))
        _C["dt"] = s.montecarlo.dt_s
    return _C


def _dcm(phi, th, psi):
    """Body to NED, 3-2-1 Euler angles (written out)."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(th), math.sin(th),
                              math.cos(psi), math.sin(psi))  # fmt: skip
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])  # fmt: skip


def _v_air(x):
    V, a, b = x[3], x[4], x[5]
    vb = V * np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)])
    return _dcm(x[6], x[7], x[8]) @ vb


def _acquire(inst, x, keys, k=K):
    x = jnp.asarray(x, F64)
    env = environment(_setup()["city"], x[:12])
    npar, fpar = noise_params(inst, F64), noise_params(inst, F64, filter=True)
    f = jax.jit(jax.vmap(lambda kk: sa.acquire(inst, x, env, kk, k, F64, npar, fpar)))
    return f(keys)


def _geometry(inst, x, k=K):
    """``(u (ns, 3), used (ns,))`` by hand: satellites at ``t = k dt``, above the mask,
    healthy, the ``max_sats`` highest (line of sight: above every roof)."""
    b = inst.extra.bound
    sat = np.asarray(sat_local(jax.tree_util.tree_map(jnp.asarray, b.orbits), k * b.dt_s,
                               b.origin))  # fmt: skip
    d = sat - np.asarray(x[:3])[None, :]
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    el = np.arcsin(u[:, 2])
    ok = (el > math.radians(inst.extra.mask_deg)) & np.asarray(b.orbits.healthy)
    order = np.argsort(-np.where(ok, el, -10.0))[: inst.extra.max_sats]
    used = np.zeros(len(el), bool)
    used[order[ok[order]]] = True
    return u, used


def _G(u):
    return np.concatenate([-u[:, :2], u[:, 2:3], np.ones((len(u), 1))], axis=1)


def _velocity(z, aux):
    """The receiver's velocity ``v = L z`` from the whitened measurement (batched)."""
    return np.einsum("nij,nj->ni", np.linalg.inv(np.asarray(aux.L_inv)), np.asarray(z))


def test_velocity_noise_matches_the_geometry_covariance():
    """Over 2000 draws at a fixed state the velocity error has mean 0 and covariance
    ``sigma^2 [(G^T G)^-1]_{3x3}`` of the geometry derived here: per component the sample
    variance over the stated one within 4 standard errors (``sqrt(2/(n-1))``) of 1, the mean
    within 4 (``sqrt(P_jj/n)``) of 0, the whitened correlations within 4.5/sqrt(n); the
    receiver's reported covariance equals the derived one."""
    inst = _setup()["suite"]["v"]
    z, sig, valid, aux = _acquire(inst, X_SKY, jax.random.split(jax.random.PRNGKey(3), N))
    assert bool(np.all(np.asarray(valid))) and np.all(np.asarray(sig) == 1.0)
    u, used = _geometry(inst, np.asarray(X_SKY))
    G = _G(u[used])
    P = SIGMA**2 * np.linalg.inv(G.T @ G)[:3, :3]
    L = np.linalg.inv(np.asarray(aux.L_inv[0]))
    np.testing.assert_allclose(L @ L.T, P, rtol=1e-9)
    e = _velocity(z, aux) - _v_air(np.asarray(X_SKY))
    n = e.shape[0]
    var = e.var(axis=0, ddof=1) / np.diag(P)
    mean = e.mean(axis=0) / np.sqrt(np.diag(P) / n)
    stats = f"variance / stated {var} (4 s.e. {4 * math.sqrt(2 / (n - 1)):.3f}), mean/s.e. {mean}"
    assert np.all(np.abs(var - 1) < 4 * math.sqrt(2 / (n - 1))), stats
    assert np.all(np.abs(mean) < 4), stats
    w = e @ np.linalg.inv(np.linalg.cholesky(P)).T
    corr = np.corrcoef(w, rowvar=False)[~np.eye(3, dtype=bool)]
    assert np.all(np.abs(corr) < 4.5 / math.sqrt(n)), corr
    assert 4 <= used.sum() <= 12


@pytest.mark.parametrize("wind", [None, WIND], ids=["still", "wind"])
def test_zero_noise_gives_the_true_ground_velocity(wind):
    """Without range-rate noise (the clock drift still drawn and estimated) the receiver's
    velocity is the true ground velocity to 1e-9 m/s: ``C_nb v_b`` in still air, ``C_nb v_b +
    wind`` with the wind carried after the state (as the engine gives it in wind)."""
    inst = _setup()["suite"]["v"]
    quiet = dataclasses.replace(inst, extra=dataclasses.replace(inst.extra, sigma_mps=0.0))
    x = np.asarray(X_SKY + (wind or []), float)
    z, _, valid, aux = _acquire(quiet, x, jax.random.split(jax.random.PRNGKey(1), 4))
    assert bool(np.all(np.asarray(valid)))
    want = _v_air(x) + (np.asarray(wind) if wind else 0.0)
    np.testing.assert_allclose(_velocity(z, aux), np.broadcast_to(want, (4, 3)), atol=1e-9)


def test_the_stage_in_wind_measures_air_plus_wind():
    """The engine's sensor stage in wind (``in_air``, the truth model of the ground-relative
    components): the acquisition gets ``[x, wind]``, so the zero-noise velocity is ``v_air +
    wind`` (not the air velocity)."""
    from urbannav.sensors.delay_line import DelayLine
    from urbannav.sensors.schedule import from_seconds

    inst = _setup()["suite"]["v"]
    quiet = dataclasses.replace(inst, extra=dataclasses.replace(inst.extra, sigma_mps=0.0))
    truth = air_ground.ground_model(quiet, quiet.meas_model())
    x = jnp.asarray(X_SKY + WIND, F64)
    env = environment(_setup()["city"], x[:12])
    sch = from_seconds(rate_hz=1.0, delay_s=0.0, dt_s=_setup()["dt"])
    tmpl = sa.aux_template(quiet, F64)
    n = 2
    aux0 = jax.tree_util.tree_map(lambda t: jnp.zeros((n, *t.shape), t.dtype), tmpl)
    line = DelayLine(jnp.zeros((n, 3), F64), jnp.ones((n, 3), F64), jnp.zeros(n, bool), aux0)
    npar, fpar = noise_params(quiet, F64), noise_params(quiet, F64, filter=True)
    _, arr, diag = stage.sense(quiet, sch, line, jnp.int32(K), jax.random.PRNGKey(0), x, env, F64,
                               npar, fpar, truth_model=truth, in_air=True,
                               diag=jnp.zeros(2, F64))  # fmt: skip
    assert bool(arr.valid)
    v = np.linalg.solve(np.asarray(arr.aux.L_inv), np.asarray(arr.z))
    np.testing.assert_allclose(v, _v_air(np.asarray(X_SKY)) + np.asarray(WIND), atol=1e-9)
    assert float(diag[0]) >= 4


def test_nlos_error_is_the_rate_of_the_excess_path():
    """With ``nlos = "reflect"`` in the street, at zero noise, the velocity error is the WLS
    image of the reflected satellites' excess-path rates, ``[(G^T G)^-1 G^T e_dot]_{3}``, with
    ``e_dot`` by central differences of the excess path along the true motion of receiver and
    satellites (h = 1 ms)."""
    inst = _setup()["suite"]["vr"]
    quiet = dataclasses.replace(inst, extra=dataclasses.replace(inst.extra, sigma_mps=0.0))
    x = np.asarray(X_STREET, float)
    z, _, valid, aux = _acquire(quiet, x, jax.random.split(jax.random.PRNGKey(2), 2))
    assert bool(np.all(np.asarray(valid)))
    b = inst.extra.bound
    orb = jax.tree_util.tree_map(jnp.asarray, b.orbits)
    scene = jax.tree_util.tree_map(jnp.asarray, b.scene)
    v = _v_air(x)
    vp = np.array([v[0], v[1], -v[2]])
    t0, h = K * b.dt_s, 1e-3

    def vis(dt):
        s = sat_local(orb, t0 + dt, b.origin)
        return receiver_visibility(scene, jnp.asarray(x[:3] + vp * dt), s, orb.healthy,
                                   mask_deg=10.0, nlos="reflect", max_sats=12)  # fmt: skip

    (v0, sel), (vplus, sel_p), (vminus, sel_m) = vis(0.0), vis(h), vis(-h)
    sel = np.asarray(sel)
    assert np.array_equal(sel, np.asarray(sel_p)) and np.array_equal(sel, np.asarray(sel_m))
    used = np.asarray(v0.received)[sel]
    nlos = np.asarray(v0.nlos)[sel] & used
    assert nlos.sum() >= 1 and used.sum() >= 4
    e_dot = (np.asarray(vplus.excess_m) - np.asarray(vminus.excess_m))[sel] / (2 * h)
    s0 = np.asarray(sat_local(orb, t0, b.origin))[sel]
    d = s0 - x[:3]
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    G = _G(u[used])
    bias = np.linalg.solve(G.T @ G, G.T @ e_dot[used])[:3]
    assert np.max(np.abs(bias)) > 0.01  # the reflections matter here
    err = _velocity(z, aux)[0] - v
    np.testing.assert_allclose(err, bias, atol=1e-5)


def test_h_and_its_jacobian():
    """``h(x) = L^-1 v_g(x)``: the value by hand (12 states, and 14 with the estimated wind
    added), and ``jacfwd`` against central differences (step 1e-6)."""
    inst = _setup()["suite"]["v"]
    mm = inst.meas_model()
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    aux = type(sa.aux_template(inst, F64))(jnp.asarray(A))
    for n in (12, 14):
        x = np.asarray(X_STREET + [1.5, -2.5][: n - 12], float)
        want = A @ (_v_air(x) + (np.array([x[12], x[13], 0.0]) if n == 14 else 0.0))
        hx, H = mm.jacobian(jnp.asarray(x), aux)
        np.testing.assert_allclose(np.asarray(hx), want, rtol=1e-12, atol=1e-12)
        fd = np.zeros((3, n))
        for j in range(n):
            dx = np.zeros(n)
            dx[j] = 1e-6
            fd[:, j] = (np.asarray(mm.predict(jnp.asarray(x + dx), aux))
                        - np.asarray(mm.predict(jnp.asarray(x - dx), aux))) / 2e-6  # fmt: skip
        np.testing.assert_allclose(np.asarray(H), fd, atol=1e-6)
        assert np.all(np.asarray(H)[:, [0, 1, 2, 9, 10, 11]] == 0)


BASE = """
name = "t"
[city]
preset = "high-canyon"
[guidance]
profile = "centreline"
alt_m = 50.0
[sensors.ahrs]
type = "ahrs"
[sensors.gv]
type = "gnss_velocity"
{gv}
[montecarlo]
runs = 2
duration_s = 1.0
"""


@pytest.mark.parametrize(
    "gv, field",
    [
        ("doppler_sigma_mps = nan", "sensors.gv.doppler_sigma_mps"),
        ("doppler_sigma_mps = inf", "sensors.gv.doppler_sigma_mps"),
        ("doppler_sigma_mps = 0.0", "sensors.gv.doppler_sigma_mps"),
        ("doppler_sigma_mps = -0.1", "sensors.gv.doppler_sigma_mps"),
        ('doppler_sigma_mps = "fast"', "sensors.gv.doppler_sigma_mps"),
        ("noise = { range_rate = nan }", "sensors.gv.noise.range_rate"),
        ("noise = { x_N = 1.0 }", "sensors.gv.noise.x_N"),
        ("doppler_sigma_mps = 0.1\nnoise = { range_rate = 0.1 }", "sensors.gv.doppler_sigma_mps"),
        ("mask_deg = nan", "sensors.gv.mask_deg"),
        ('coupling = "tight"', "sensors.gv.coupling"),
    ],
)
def test_bad_input_exits_2_naming_the_field(tmp_path, capsys, gv, field):
    f = tmp_path / "s.toml"
    f.write_text(BASE.format(gv=gv))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as ex:
        main(["run", str(f), "-o", str(out)])
    err = capsys.readouterr().err
    assert ex.value.code == 2, err
    assert field in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_closed_loop_ekf_fuses_it():
    """The high canyon at 50 m with the gnss type and a gnss_velocity sensor (2 runs, 2 s,
    EKF): the run completes, the velocity sensor was fused (acquisitions at 1 and 2 s, 0.1 s
    delay: 1 in 2 s) and its NIS mean is finite; its diagnostics count >= 4 satellites."""
    import urbannav
    from urbannav.config import dumps_toml

    d = {
        "name": "gv-loop",
        "city": {"preset": "high-canyon", "origin": [42.2808, -83.743, 222.0]},
        "guidance": {"profile": "centreline", "alt_m": 50.0, "airspeed_mps": 30.0},
        "sensors": {"ahrs": {"type": "ahrs"}, "ads": {"type": "ads"}, "imu": {"type": "imu"},
                    "gnss": {"type": "gnss", "constellations": ["gps", "galileo"]},
                    "gv": {"type": "gnss_velocity", "constellations": ["gps", "galileo"],
                           "nlos": "reflect"}},
        "filter": {"kind": "ekf", "delay_compensation": True},
        "montecarlo": {"runs": 2, "seed": 1, "duration_s": 2.0, "dt_s": 0.01,
                       "epoch": "2024-06-01T12:00:00Z", "precision": "float64"},
        "output": {"record_every_steps": 50},
    }  # fmt: skip
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "gv.toml"
        f.write_text(dumps_toml(d))
        ds = urbannav.run(str(f))
    gi = list(ds.sensor.values).index("gv")
    assert np.all(ds.nis_count.values[:, gi] >= 1)
    nis = ds.nis_mean.values[:, gi]
    assert np.all(np.isfinite(nis)), nis
    assert np.all(np.isfinite(ds.estimate.values))
    assert np.nanmin(ds.gv_sats_used.values) >= 4
