"""The gnss sensor's NLOS option, coupling, mask, sigma(el) and availability are traced inputs
of one compiled program (issue 13: the transitions study's time).

Checked on the engine's own path (``urbannav.sweep`` -> tasks -> ``TaskCache`` -> compiled
runner, and ``urbannav.run`` for a point alone):

* the traced NLOS flag gives exactly the static option's visibility (the reflection search in
  a ``lax.cond``);
* points that differ only in these settings share one program, and a point run on the program
  compiled for another point's settings (reflect + tight, mask 10 deg) gives what it gives
  alone (exclude + loose, mask 15 deg, other sigmas);
* with ``share_suites`` the table GPS and the geometry receiver share one program too: each
  point computes what it computes without the other's sensor (up to rounding), and a receiver
  switched off everywhere records NaN diagnostics, as a point without it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import urbannav
from urbannav.city import generate
from urbannav.config import dumps_toml
from urbannav.gnss.almanac import nominal_gps
from urbannav.gnss.frames import DEFAULT_EPOCH, DEFAULT_ORIGIN, ecef_to_local, utc_to_gps_seconds
from urbannav.gnss.orbits import orbit_set, sat_ecef
from urbannav.gnss.visibility import scene_from_city, visibility
from urbannav.sweeps.tasks import TaskCache

FIELDS = ("truth", "estimate", "std", "nees")
DIAG = ("sats_received", "sats_nlos", "hdop", "pdop", "fix")


def test_traced_nlos_flag_equals_the_static_option():
    city = generate.preset("high-canyon")
    scene = scene_from_city(city, dtype=jnp.float64)
    orb = orbit_set(nominal_gps(DEFAULT_EPOCH), utc_to_gps_seconds(DEFAULT_EPOCH))
    sat = jnp.asarray(np.asarray(ecef_to_local(sat_ecef(orb, 0.0), DEFAULT_ORIGIN)))
    rng = np.random.default_rng(5)
    pos = jnp.asarray(np.column_stack([rng.uniform(0, 300, 40), rng.uniform(-8, 8, 40),
                                       rng.uniform(10, 60, 40)]))  # fmt: skip

    def traced(flag, mask):
        return jax.vmap(lambda p: visibility(scene, p, sat, mask_deg=mask, nlos=flag))(pos)

    run = jax.jit(traced)
    n_nlos = 0
    for name, flag in (("exclude", False), ("reflect", True)):
        for mask in (10.0, 20.0):
            want = jax.jit(jax.vmap(lambda p, n=name, m=mask: visibility(
                scene, p, sat, mask_deg=m, nlos=n)))(pos)  # fmt: skip
            got = run(jnp.asarray(flag), jnp.asarray(mask))
            for f in want._fields:
                a, b = np.asarray(getattr(got, f)), np.asarray(getattr(want, f))
                if a.dtype == bool:  # which satellites: exactly
                    np.testing.assert_array_equal(a, b, err_msg=f)
                else:  # angles and excess paths: the two programs round alike to 1e-12
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=f)
            n_nlos += int(np.sum(want.nlos))
    assert n_nlos > 0  # the reflect branch really found reflections


def _base(tmp_path):
    d = {
        "name": "gnss-traced",
        "city": {"preset": "high-canyon"},
        "vehicle": {"params": "aerosonde-paper"},
        "guidance": {"profile": "centreline", "alt_m": 50.0, "airspeed_mps": 30.0},
        "sensors": {
            "ahrs": {"type": "ahrs"},
            "ads": {"type": "ads"},
            "gps": {"type": "gps", "rate_hz": 2.0, "delay_s": 0.1},
            "gnss": {"type": "gnss", "rate_hz": 2.0, "delay_s": 0.1,
                     "constellations": ["gps", "galileo"]},
        },  # fmt: skip
        "filter": {"kind": "ekf", "delay_compensation": True},
        "montecarlo": {"runs": 2, "seed": 11, "duration_s": 3.0, "dt_s": 0.01,
                       "precision": "float64"},
        "output": {"record_every_steps": 25},
    }  # fmt: skip
    f = tmp_path / "base.toml"
    f.write_text(dumps_toml(d))
    return f


#: (label, gps enabled, gnss enabled, nlos, coupling, mask, pseudorange_a): the first point
#: (the program every shared point runs on) has the other settings than the second
POINTS = [
    ("reflect tight", False, True, "reflect", "tight", 10.0, 3.0),
    ("exclude loose", False, True, "exclude", "loose", 15.0, 5.0),
    ("table", True, False, "exclude", "loose", 10.0, 3.0),
]
PATHS = [
    "sensors.gps.enabled",
    "sensors.gnss.enabled",
    "sensors.gnss.nlos",
    "sensors.gnss.coupling",
    "sensors.gnss.mask_deg",
    "sensors.gnss.noise.pseudorange_a",
]


def _study(base, share: bool, points=POINTS) -> dict:
    return {
        "name": f"gnss_traced_{share}",
        "base": str(base),
        "runs": 2,
        "chunk_runs": 2,
        "share_suites": share,
        "axes": [
            {
                "name": "gps",
                "paths": PATHS,
                "values": [list(p[1:]) for p in points],
                "labels": [p[0] for p in points],
            }
        ],
    }


def _sweep(study, out, cache=None):
    cache = TaskCache() if cache is None else cache
    ds = urbannav.sweep(study, out_dir=out, cache=cache)
    return ds, sum(len(r) for r in cache.runners.values())


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("traced")
    base = _base(tmp)
    own, n_own = _sweep(_study(base, False), tmp / "own")
    shared, n_shared = _sweep(_study(base, True), tmp / "shared")
    alone, n_alone = _sweep(_study(base, False, POINTS[1:2]), tmp / "alone")
    return own, n_own, shared, n_shared, alone, n_alone


def test_gnss_settings_are_traced_one_program_per_suite(sweeps):
    own, n_own, shared, n_shared, alone, n_alone = sweeps
    # without sharing: the two geometry points share one program, the table point has its own
    assert n_own == 2 and n_shared == 1 and n_alone == 1
    # the "exclude loose" point on the program compiled for "reflect tight" (own[1]) gives
    # exactly what its own program gives (alone[0])
    for f in (*FIELDS, *(f"gnss_{d}" for d in DIAG)):
        a, b = np.asarray(own[f])[1], np.asarray(alone[f])[0]
        np.testing.assert_array_equal(a, b, err_msg=f)
    # not vacuous: the settings are really used (reflections, other estimates)
    nlos = np.asarray(own["gnss_sats_nlos"])
    assert np.nanmax(nlos[0]) > 0 and np.nanmax(nlos[1]) == 0
    assert not np.allclose(np.asarray(own["estimate"])[0], np.asarray(own["estimate"])[1])


def test_shared_table_and_geometry_gps_give_each_points_own_results(sweeps):
    own, _, shared, _, _, _ = sweeps
    for f in FIELDS:
        a, b = np.asarray(own[f]), np.asarray(shared[f])
        assert np.all(np.isfinite(a)) and a.shape == b.shape
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9, err_msg=f)
    for d in DIAG:
        a, b = np.asarray(own[f"gnss_{d}"]), np.asarray(shared[f"gnss_{d}"])
        # the table point: no receiver (own) or one switched off everywhere (shared): NaN
        assert np.all(np.isnan(a[2])) and np.all(np.isnan(b[2])), d
        np.testing.assert_allclose(b[:2], a[:2], rtol=1e-9, atol=1e-9, err_msg=d)
    assert np.all(np.asarray(shared["gnss_fix"])[:2] >= 0)
