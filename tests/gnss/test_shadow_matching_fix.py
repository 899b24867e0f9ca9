"""Shadow matching as a position measurement of the gnss receiver (issue 33, item 4:
``[sensors.gnss] shadow_matching = true``, :mod:`urbannav.gnss.shadow_fix`), through the
engine's acquisition path, the closed loop and the CLI.

Independent truth: the true positions the test places the receiver at (its across-street error
is measured against them); the information-form fusion ``P = (P_f^-1 + n n^T / s^2)^-1``
computed here in NumPy from the plain receiver's reported covariance (same key: same
pseudorange draws), the street's normal ``n`` = east (the high canyon's street runs south-north)
and the reported across-street sigma ``s``; the receiver without the key, bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city import generate
from urbannav.cli.main import main
from urbannav.gnss.frames import DEFAULT_EPOCH, DEFAULT_ORIGIN
from urbannav.gnss.site import Site
from urbannav.sensors import acquisition as smodels
from urbannav.sensors.suite import SensorConfig, build_suite

ROOT = Path(__file__).resolve().parents[2]
CANYON = ROOT / "scenarios" / "examples" / "gnss_canyon.toml"
DT = 0.01


def _inst(city, **kw):
    cfg = SensorConfig(name="gnss", type="gnss", nlos="reflect", constellations=["gps", "galileo"],
                       **kw)  # fmt: skip
    return build_suite([cfg], DT, city=city, site=Site(DEFAULT_ORIGIN, DEFAULT_EPOCH, DT))["gnss"]


def _batch(inst, X, K, keys, prior):
    """Fix position, its reported covariance (from the whitening), valid, diagnostics."""
    env = smodels.make_env(3, 1)

    def one(x, k, key):
        kw = {"prior": (x, jnp.zeros((12, 12)))} if prior else {}
        out, diag = smodels.acquire_diagnostics(inst, x, env, key, k, jnp.float64, **kw)
        L = jnp.linalg.inv(out[3].L_inv[:3, :3])
        return L @ out[0][:3], L @ L.T, out[2], jnp.stack(diag), out

    return jax.jit(jax.vmap(one))(X, K, keys)


def _points(h_m=12.0):
    """Low points along the high canyon's street (blocks and cross streets), 4 epochs."""
    epochs = (0, 30_000, 60_000, 90_000)
    P = np.array([(n, e, h_m, k) for n in np.linspace(-200.0, 600.0, 9)
                  for e in (-6.0, -2.0, 2.0, 6.0) for k in epochs])  # fmt: skip
    X = jnp.zeros((len(P), 12)).at[:, :3].set(P[:, :3]).at[:, 3].set(20.0)
    keys = jax.random.split(jax.random.PRNGKey(1), len(P))
    return P, X, jnp.asarray(P[:, 3].astype(int)), keys


@pytest.fixture(scope="module")
def canyon_fixes():
    city = generate.preset("high-canyon")
    on, off, plain = (_inst(city, shadow_matching=v) for v in (True, False, None))
    P, X, K, keys = _points()
    return {
        "P": P,
        "names": smodels.diagnostic_names(on),
        "on": _batch(on, X, K, keys, True),
        "off": _batch(off, X, K, keys, True),
        "plain": _batch(plain, X, K, keys, False),
    }


def test_zero_error_prior_shrinks_the_across_street_error(canyon_fixes):
    """144 acquisitions (36 street points x 4 epochs, h = 12 m, reflections on, exact prior):
    the combined fix's across-street (x_E) RMS error is below 0.7 x the WLS fix's over every
    valid fix, and below 0.3 x over those where shadow matching was used. Measured 10.3 vs
    22.6 m and 2.2 vs 27.4 m (63 used): the WLS error is dominated by a few NLOS-biased fixes
    with poor geometry, so the tolerance is a ratio with a wide margin, not a standard error."""
    c = canyon_fixes
    d = dict(zip(c["names"], np.asarray(c["on"][3]).T, strict=True))
    ok = np.asarray(c["on"][2]) & np.asarray(c["plain"][2])
    used = ok & (d["sm_used"] == 1.0)
    assert used.sum() >= 30 and np.all(d["sm_candidates"] > 0)
    e_sm = np.asarray(c["on"][0])[:, 1] - c["P"][:, 1]
    e_wls = np.asarray(c["plain"][0])[:, 1] - c["P"][:, 1]

    def rms(e, m):
        return float(np.sqrt(np.mean(e[m] ** 2)))

    assert rms(e_sm, ok) < 0.7 * rms(e_wls, ok), (rms(e_sm, ok), rms(e_wls, ok))
    assert rms(e_sm, used) < 0.3 * rms(e_wls, used), (rms(e_sm, used), rms(e_wls, used))


def test_combined_covariance_is_the_information_form(canyon_fixes):
    """``P = (P_wls^-1 + n n^T / s^2)^-1`` with ``n`` = east and ``s`` the reported
    ``sm_across_sigma_m`` where used; the WLS covariance itself where not."""
    c = canyon_fixes
    d = dict(zip(c["names"], np.asarray(c["on"][3]).T, strict=True))
    P_on, P_wls = np.asarray(c["on"][1]), np.asarray(c["plain"][1])
    valid = np.asarray(c["plain"][2])
    n = np.array([0.0, 1.0, 0.0])
    n_used = 0
    for i in np.flatnonzero(valid):
        if d["sm_used"][i] == 1.0:
            want = np.linalg.inv(
                np.linalg.inv(P_wls[i]) + np.outer(n, n) / d["sm_across_sigma_m"][i] ** 2
            )
            np.testing.assert_allclose(P_on[i], want, rtol=1e-6, atol=1e-8)
            n_used += 1
        else:
            np.testing.assert_allclose(P_on[i], P_wls[i], rtol=1e-12)
    assert n_used >= 30


def test_false_is_the_receiver_without_the_key_bit_for_bit(canyon_fixes):
    c = canyon_fixes
    off, plain = c["off"][4], c["plain"][4]
    for a, b in zip(jax.tree_util.tree_leaves(off), jax.tree_util.tree_leaves(plain), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    d = dict(zip(c["names"], np.asarray(c["off"][3]).T, strict=True))
    assert all(np.all(np.isnan(d[k])) for k in ("sm_candidates", "sm_across_sigma_m", "sm_used"))


def test_closed_loop_runs_with_finite_nis_and_no_worse_rms(runners):
    """The canyon example (reflections, loose, EKF), 2 runs of 3 s: finite NIS of the gnss
    sensor, and the horizontal RMS over t >= 1 s with shadow matching at most 1.25 x the
    receiver's without (+ 0.25 m: two runs of three fixes are a small sample); ``true`` and
    ``false`` are one compiled structure."""
    from urbannav.config import load_scenario
    from urbannav.sim.runners import structure_key
    from urbannav.sim.setup import build_model
    from urbannav.sweeps.point import run_study

    base = ["montecarlo.duration_s=3", "montecarlo.runs=2", "output.record_every_steps=10"]
    sc = {v: load_scenario(CANYON, [*base, f"sensors.gnss.shadow_matching={v}"])
          for v in ("true", "false")}  # fmt: skip
    assert len({structure_key(build_model(s)) for s in sc.values()}) == 1
    rms = {}
    for v, s in sc.items():
        ds = run_study(s, cache=runners)
        gi = list(ds.sensor.values).index("gnss")
        assert np.all(np.isfinite(ds.nis_mean.values[:, gi])), ds.nis_mean.values
        e = ds.estimate.values - ds.truth.values
        late = ds.time.values >= 1.0
        rms[v] = float(np.sqrt(np.mean(e[:, late, 0] ** 2 + e[:, late, 1] ** 2)))
    assert rms["true"] <= 1.25 * rms["false"] + 0.25, rms


def _cli(tmp_path, capsys, preset, extra):
    text = CANYON.read_text().replace('preset = "high-canyon"', f'preset = "{preset}"')
    text = text.replace('coupling = "loose"', extra)
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as ex:
        main(["run", str(f), "-o", str(out), "--runs", "1", "--set", "montecarlo.duration_s=1"])
    err = capsys.readouterr().err
    return ex.value.code, err, out


@pytest.mark.parametrize(
    "preset, extra, message",
    [
        ("open", 'coupling = "loose"\nshadow_matching = true', "without a city model"),
        ("high-canyon", 'coupling = "tight"\nshadow_matching = true', "loose coupling only"),
    ],
)  # fmt: skip
def test_refusals_via_the_cli(tmp_path, capsys, preset, extra, message):
    code, err, out = _cli(tmp_path, capsys, preset, extra)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and not out.exists(), err
    assert "sensors.gnss.shadow_matching" in err and message in err, err
