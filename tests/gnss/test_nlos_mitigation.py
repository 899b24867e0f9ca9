"""3D-mapping-aided NLOS handling in the gnss receiver (issue 33, item 3:
``[sensors.gnss] nlos_mitigation``), through the engine's acquisition path and the closed loop.

Independent truth: at a prior with zero error and zero covariance the prediction is the truth's
own visibility (the receiver's ``sats_nlos`` diagnostic, computed by the truth's ray tests), so
``3dma-exclude`` takes out exactly the NLOS satellites and no LOS one; ``none`` is bit for bit
the receiver without the key; in the closed loop on the canyon example with reflections (the
truth carrying the filter's Q, so that the filter's model is the truth's) the excluding
receiver keeps the EKF's NEES in its 95 % band and its RMS within 20 % of a receiver that
never receives an NLOS signal (``nlos = "exclude"``), and the unmitigated one does neither.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city import generate
from urbannav.errors import InputError
from urbannav.gnss.frames import DEFAULT_EPOCH, DEFAULT_ORIGIN
from urbannav.gnss.site import Site
from urbannav.sensors import acquisition as smodels
from urbannav.sensors.suite import SensorConfig, build_suite

ROOT = Path(__file__).resolve().parents[2]
DT = 0.01


def _inst(city, **kw):
    cfg = SensorConfig(name="gnss", type="gnss", nlos="reflect", constellations=["gps", "galileo"],
                       **kw)  # fmt: skip
    return build_suite([cfg], DT, city=city, site=Site(DEFAULT_ORIGIN, DEFAULT_EPOCH, DT))["gnss"]


def _acquirer(inst, seed=3):
    """The engine's acquisition of ``inst`` as one jitted program of ``(x, k, prior)``: called
    eagerly, each of its ``lax.cond``s would compile programs again at every call (one call
    loop of this file's first test held 34,000 memory mappings of compiled code that way)."""
    env = smodels.make_env(3, 1)
    names = smodels.diagnostic_names(inst)

    @jax.jit
    def one(x, k, prior):
        key = jax.random.PRNGKey(seed)
        out, diag = smodels.acquire_diagnostics(inst, x, env, key, k, jnp.float64, prior=prior)
        return out, jnp.stack(diag)

    def acquire(x, k, prior=None):
        out, diag = one(x, jnp.int32(k), prior)
        return out, dict(zip(names, (float(v) for v in diag), strict=True))

    return acquire


def _canyon_points():
    """Low points in the high canyon's street at several steps (epochs)."""
    return [(n, e, 12.0, k) for n in (-40.0, 0.0, 35.0) for e in (-3.0, 4.0) for k in (0, 90_000)]


def test_zero_error_prior_excludes_exactly_the_nlos_satellites():
    city = generate.preset("high-canyon")
    insts = {k: _inst(city, nlos_mitigation=k) for k in ("3dma-exclude", "3dma-weight", "none")}
    assert smodels.diagnostic_names(_inst(city)) == smodels.diagnostic_names(insts["none"])[:-2]
    excl, weight, none = (_acquirer(i) for i in insts.values())
    plain = _acquirer(_inst(city))
    total_nlos = 0
    for n, e, h, k in _canyon_points():
        x = jnp.zeros(12).at[0].set(n).at[1].set(e).at[2].set(h).at[3].set(20.0)
        prior = (x, jnp.zeros((12, 12)))
        _, d = excl(x, k, prior)
        assert d["mitigated_nlos"] == d["sats_nlos"] and d["mitigated_los"] == 0.0, (n, e, k, d)
        total_nlos += d["sats_nlos"]
        _, dw = weight(x, k, prior)
        assert dw["mitigated_nlos"] == d["sats_nlos"] and dw["mitigated_los"] == 0.0
        # "none" predicts nothing away: the same measurement as the receiver without the key
        out_n, dn = none(x, k, prior)
        out_p, dp = plain(x, k)
        assert dn["mitigated_nlos"] == 0.0 and dn["mitigated_los"] == 0.0
        for a, b in zip(jax.tree_util.tree_leaves(out_n), jax.tree_util.tree_leaves(out_p),
                        strict=True):  # fmt: skip
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        # weighting inflates the reported covariance of the fix (loose: R = L L^T)
        if d["sats_nlos"] > 0 and d["fix"] == 1.0:
            Lw = np.linalg.inv(np.asarray(weight(x, k, prior)[0][3].L_inv))[:3, :3]
            Ln = np.linalg.inv(np.asarray(out_n[3].L_inv))[:3, :3]
            assert np.trace(Lw @ Lw.T) > np.trace(Ln @ Ln.T)
    assert total_nlos >= 3  # the canyon does reflect signals at these points


def test_bad_mitigation_settings_name_the_field():
    from urbannav.config import scenario_from_dict
    from urbannav.config.toml_text import read_toml

    data = read_toml(ROOT / "scenarios" / "examples" / "gnss_canyon.toml")
    for key, value in (("nlos_mitigation", "shadow"), ("nlos_sigma_m", -1.0)):
        d = {
            **data,
            "sensors": {**data["sensors"], "gnss": {**data["sensors"]["gnss"], key: value}},
        }
        with pytest.raises(InputError) as e:
            scenario_from_dict(d)
        assert f"sensors.gnss.{key}" in str(e.value.field), e.value
    with pytest.raises(InputError) as e:  # only a gnss receiver takes it
        build_suite([SensorConfig(name="gps", type="gps", nlos_mitigation="none")], DT)
    assert e.value.field == "sensors.gps.nlos_mitigation"


def test_exclusion_in_the_closed_loop_shares_one_program(runners):
    """Canyon example with reflections, 8 runs of 10 s, the filter's model made the truth's
    (``vehicle.truth_process_noise = true``: the truth carries the EKF's Q, so that a NEES
    band judges the GNSS and not the paper's Q tuning). Issue 33's closed-loop check: the
    excluding receiver keeps the EKF's 12-state NEES (mean over the runs) inside its 95 % band
    for at least 90 % of the recorded times and its final horizontal RMS within 20 % of a
    receiver that never receives NLOS signals (measured: 97 % and +9 %); the unmitigated one
    (the planted defect: the mitigation switched off) fails both (34 %, +77 %). Also the
    time-RMS over t >= 3 s within 20 %, the unmitigated one above; all four settings (and
    3dma-weight) are one compiled structure."""
    from urbannav.config import load_scenario
    from urbannav.results.metrics import nees_band
    from urbannav.sim.runners import structure_key
    from urbannav.sim.setup import build_model
    from urbannav.sweeps.point import run_study

    path = ROOT / "scenarios" / "examples" / "gnss_canyon.toml"
    runs = 8
    base = ["montecarlo.duration_s=10", f"montecarlo.runs={runs}", "output.record_every_steps=10",
            "vehicle.truth_process_noise=true"]  # fmt: skip
    cases = {
        "los_only": ["sensors.gnss.nlos=exclude", "sensors.gnss.nlos_mitigation=none"],
        "reflect": ["sensors.gnss.nlos_mitigation=none"],
        "3dma": ["sensors.gnss.nlos_mitigation=3dma-exclude"],
    }
    sc = {k: load_scenario(path, [*base, *v]) for k, v in cases.items()}
    weight = load_scenario(path, [*base, "sensors.gnss.nlos_mitigation=3dma-weight"])
    keys = {structure_key(build_model(s)) for s in (*sc.values(), weight)}
    assert len(keys) == 1
    assert structure_key(build_model(load_scenario(path, base))) not in keys  # unset: another
    lo, hi = nees_band(runs)
    rms, final, in_band = {}, {}, {}
    for name, s in sc.items():
        ds = run_study(s, cache=runners)
        e = ds.estimate.values - ds.truth.values
        late = ds.time.values >= 3.0
        rms[name] = float(np.sqrt(np.mean(e[:, late, 0] ** 2 + e[:, late, 1] ** 2)))
        final[name] = float(np.sqrt(np.mean(e[:, -1, 0] ** 2 + e[:, -1, 1] ** 2)))
        nees_t = np.mean(ds.nees.values, axis=0)
        in_band[name] = float(np.mean((nees_t >= lo) & (nees_t <= hi)))
        if name == "3dma":
            assert np.nanmean(ds.gnss_mitigated_nlos.values) > 1.0  # it did take some out
    assert in_band["3dma"] >= 0.9 and in_band["reflect"] < 0.9, in_band
    assert final["3dma"] < 1.2 * final["los_only"] < final["reflect"], final
    assert rms["3dma"] < 1.2 * rms["los_only"], rms
    assert rms["reflect"] > 1.2 * rms["los_only"], rms


def test_receiver_raim_is_wired_into_the_fix():
    """``raim = true`` in the receiver (issue 33, item 2; the FDE's statistics are tested in
    ``test_raim.py``): at 12 canyon points and epochs with reflections, 16 draws each, the FDE
    excludes satellites somewhere, a fix whose final test fails is not valid, and ``raim =
    false`` is the receiver without the key bit for bit (one program for both values)."""
    city = generate.preset("high-canyon")
    on, off, plain = (_inst(city, raim=True), _inst(city, raim=False), _inst(city))
    names = smodels.diagnostic_names(on)
    assert names[-3:] == ("raim_excluded", "raim_flagged", "hpl_m")
    env = smodels.make_env(3, 1)

    def program(inst):
        prior = (lambda x: (x, jnp.zeros((12, 12)))) if smodels.uses_prior(inst) else None

        def one(x, k, key):
            (z, _, valid, aux), diag = smodels.acquire_diagnostics(
                inst, x, env, key, k, jnp.float64, prior=None if prior is None else prior(x)
            )
            return z, valid, jnp.stack(diag)

        return jax.jit(jax.vmap(one, in_axes=(None, None, 0)))

    f_on, f_off, f_plain = program(on), program(off), program(plain)
    excluded = 0.0
    for n, e, h, k in _canyon_points():
        x = jnp.zeros(12).at[0].set(n).at[1].set(e).at[2].set(h).at[3].set(20.0)
        keys = jax.random.split(jax.random.PRNGKey(k + 1), 16)
        z_on, v_on, d_on = (np.asarray(a) for a in f_on(x, jnp.int32(k), keys))
        z_off, v_off, d_off = (np.asarray(a) for a in f_off(x, jnp.int32(k), keys))
        z_pl, v_pl, _ = (np.asarray(a) for a in f_plain(x, jnp.int32(k), keys))
        np.testing.assert_array_equal(z_off, z_pl)  # raim = false: the plain receiver
        np.testing.assert_array_equal(v_off, v_pl)
        assert np.all(d_off[:, names.index("raim_excluded")] == 0)
        flagged = d_on[:, names.index("raim_flagged")] == 1.0
        assert not np.any(v_on & flagged)  # a failed final test: no fix
        excluded += d_on[:, names.index("raim_excluded")].sum()
    assert excluded > 0


def test_tight_raim_gates_the_reflected_satellites_at_an_exact_prior():
    """Tight coupling with ``raim = true``: each single difference is tested against the
    filter's prior (here exact: the true position, zero covariance, so ``S = R``); at 12 canyon
    points and epochs with reflections, 16 draws each, some satellites are gated out and never
    more than the NLOS ones plus a rare false alarm (a LOS row is rejected at the gate's
    false-alarm rate, 1e-3; measured: 8 gated of 304 NLOS: this canyon's excess paths, median
    6.6 m, are mostly inside a 3.3-sigma gate of the differences' 6 m), and
    ``raim = false`` is the plain tight receiver (to 1e-12 in float64: another compiled
    program, whose fusions move the last bits)."""
    city = generate.preset("high-canyon")
    on = _inst(city, coupling="tight", raim=True, raim_p_fa=1e-3)
    off = _inst(city, coupling="tight", raim=False)
    plain = _inst(city, coupling="tight")
    names = smodels.diagnostic_names(on)
    env = smodels.make_env(3, 1)

    def program(inst):
        def one(x, k, key):
            pr = (x, jnp.zeros((12, 12))) if smodels.uses_prior(inst) else None
            (z, _, valid, aux), diag = smodels.acquire_diagnostics(
                inst, x, env, key, k, jnp.float64, prior=pr
            )
            return z, aux.rows, jnp.stack(diag)

        return jax.jit(jax.vmap(one, in_axes=(None, None, 0)))

    f_on, f_off, f_plain = program(on), program(off), program(plain)
    gated = nlos = 0.0
    for n, e, h, k in _canyon_points():
        x = jnp.zeros(12).at[0].set(n).at[1].set(e).at[2].set(h).at[3].set(20.0)
        keys = jax.random.split(jax.random.PRNGKey(k + 2), 16)
        z_off, r_off, d_off = (np.asarray(a) for a in f_off(x, jnp.int32(k), keys))
        z_pl, r_pl, _ = (np.asarray(a) for a in f_plain(x, jnp.int32(k), keys))
        # another compiled program (the gates' unused arithmetic): the same to the last bits
        np.testing.assert_allclose(z_off, z_pl, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(r_off, r_pl)
        _, _, d_on = (np.asarray(a) for a in f_on(x, jnp.int32(k), keys))
        gated += d_on[:, names.index("raim_excluded")].sum()
        nlos += d_on[:, names.index("sats_nlos")].sum()
        # never more gated than there are NLOS satellites plus a rare false alarm
        assert np.all(
            d_on[:, names.index("raim_excluded")] <= d_on[:, names.index("sats_nlos")] + 1
        )
    assert nlos > 0 and gated > 0, (gated, nlos)
