"""The gnss sensor in the closed loop (``urbannav.run``): Helsinki end to end; tight coupling
with 3 satellites against a GPS-denied run; tight against loose with every satellite."""

import math

import numpy as np
import pytest

import urbannav
from urbannav.gnss.almanac import nominal_gps, write_yuma
from urbannav.gnss.frames import DEFAULT_EPOCH, DEFAULT_ORIGIN, ecef_to_local, utc_to_gps_seconds
from urbannav.gnss.orbits import orbit_set, sat_ecef

DEAD_RECKONING = {
    "ahrs": {"type": "ahrs"},
    "ads": {"type": "ads"},
    "imu": {"type": "imu"},
}


def scenario(sensors, *, city=None, guidance=None, duration_s=10.0, runs=8, **vehicle):
    return {
        "name": "gnss-loop",
        "city": city or {"preset": "open"},
        "vehicle": {"params": "aerosonde-paper", **vehicle},
        "guidance": guidance or {"profile": "centreline", "alt_m": 50.0, "airspeed_mps": 30.0},
        "sensors": {**DEAD_RECKONING, **sensors},
        "filter": {"kind": "ekf", "delay_compensation": True},
        "montecarlo": {"runs": runs, "seed": 7, "duration_s": duration_s, "dt_s": 0.01,
                       "precision": "float64"},
        "output": {"record_every_steps": 50},
    }  # fmt: skip


def run_dict(d, tmp_path, name):
    f = tmp_path / f"{name}.toml"
    from urbannav.config import dumps_toml

    f.write_text(dumps_toml(d))
    return urbannav.run(str(f))


def horizontal_sq(ds):
    """Per run, the mean over the second half of the flight of e_N^2 + e_E^2 (m^2)."""
    e = ds.truth.values - ds.estimate.values
    n = e.shape[1]
    return np.mean(e[:, n // 2 :, 0] ** 2 + e[:, n // 2 :, 1] ** 2, axis=1)


def test_helsinki_runs_end_to_end_with_the_gnss_sensor(tmp_path):
    """The shipped OSM data (481 buildings) with tight coupling and NLOS reflections."""
    d = scenario(
        {"gnss": {"type": "gnss", "coupling": "tight", "nlos": "reflect",
                  "constellations": ["gps", "galileo"]}},
        city={"preset": "helsinki"},
        guidance={"profile": "route", "alt_m": 16.0, "airspeed_mps": 30.0, "bank_max_deg": 45.0,
                  "roll_rate_max_dps": 60.0, "clearance_m": 2.0,
                  "route": {"from": {"lat": 60.1691032, "lon": 24.9361981},
                            "to": {"lat": 60.1784055, "lon": 24.9506663}}},
        duration_s=4.0,
        runs=2,
        initial_state={"x_N": -281.623, "x_E": -449.284, "psi": 0.97214},
    )  # fmt: skip
    ds = run_dict(d, tmp_path, "helsinki")
    assert np.all(np.isfinite(ds.estimate.values))
    rec = ds.gnss_sats_received.values
    assert rec.shape == ds.nees.shape and rec.min() >= 4 and rec.max() <= 12
    assert np.all(ds.gnss_sats_nlos.values <= rec)
    assert np.all(np.isfinite(ds.gnss_hdop.values)) and np.all(ds.gnss_fix.values == 1)
    gi = list(ds.sensor.values).index("gnss")
    assert np.all(ds.nis_count.values[:, gi] == 3)  # acquisitions at 1, 2, 3 s (0.1 s delay)
    # the origin of a loaded city is its own (Helsinki, from the OSM data), not the default
    from urbannav.config import scenario_from_dict
    from urbannav.gnss.site import site_for
    from urbannav.sim.setup import build_city

    s = scenario_from_dict(d)
    org = site_for(s, build_city(s)).origin
    assert abs(org.lat_deg - 60.17) < 0.05 and abs(org.lon_deg - 24.94) < 0.05


@pytest.fixture(scope="module")
def three_sat_almanac(tmp_path_factory):
    alm = nominal_gps(DEFAULT_EPOCH)
    orb = orbit_set(alm, utc_to_gps_seconds(DEFAULT_EPOCH))
    sat = np.asarray(ecef_to_local(sat_ecef(orb, 0.0), DEFAULT_ORIGIN))
    el = np.arcsin(sat[:, 2] / np.linalg.norm(sat, axis=1))
    top3 = np.argsort(el)[-3:]
    f = tmp_path_factory.mktemp("alm") / "three.yuma"
    write_yuma(type(alm)(*[np.asarray(c)[top3] for c in alm]), f)
    return str(f)


def test_tight_with_three_satellites_beats_a_gps_denied_run(tmp_path, three_sat_almanac):
    """Same runs and noise: the gnss sensor never available (GPS-denied) vs tight with the 3
    satellites (loose gets no fix from 3)."""
    g = {"type": "gnss", "almanac": three_sat_almanac, "coupling": "tight"}
    # an uncertain start (20 m horizontal): dead reckoning keeps it, the satellites remove it
    kw = {"initial_sigma": {"x_N": 20.0, "x_E": 20.0}}
    denied = run_dict(scenario({"gnss": {**g, "availability": "none"}}, **kw), tmp_path, "d")
    tight = run_dict(scenario({"gnss": g}, **kw), tmp_path, "tight3")
    loose = run_dict(scenario({"gnss": {**g, "coupling": "loose"}}, **kw), tmp_path, "loose3")
    gi = list(loose.sensor.values).index("gnss")
    assert np.all(loose.nis_count.values[:, gi] == 0)  # no fix from 3 satellites
    assert np.all(tight.nis_count.values[:, gi] > 0)
    a, b = horizontal_sq(denied), horizontal_sq(tight)
    # paired over runs: the tight runs' horizontal error is smaller, by many standard errors
    diff = a - b
    se = diff.std(ddof=1) / math.sqrt(diff.size)
    assert diff.mean() > 4 * se and np.sqrt(b.mean()) < 0.7 * np.sqrt(a.mean())


def test_tight_agrees_with_loose_with_every_satellite(tmp_path):
    """Open sky, GPS + Galileo: the two couplings carry the same information to first order;
    paired difference of the horizontal mean-square error within 3 standard errors (and both
    finish well below the dead-reckoning error)."""
    g = {"type": "gnss", "constellations": ["gps", "galileo"]}
    loose = run_dict(scenario({"gnss": {**g, "coupling": "loose"}}, runs=16), tmp_path, "l")
    tight = run_dict(scenario({"gnss": {**g, "coupling": "tight"}}, runs=16), tmp_path, "t")
    a, b = horizontal_sq(loose), horizontal_sq(tight)
    diff = a - b
    se = diff.std(ddof=1) / math.sqrt(diff.size)
    assert abs(diff.mean()) <= 3 * se + 1e-3 * a.mean()
    # and the filter's NEES is consistent for both (mean over runs and time, 12 states)
    for ds in (loose, tight):
        assert 6.0 < float(np.mean(ds.nees.values[:, 1:])) < 24.0


def test_records_carry_the_latest_acquisitions_diagnostics(tmp_path):
    """The per-step records (``gnss_*``) are the diagnostics of the sensor's latest acquisition
    at or before each record time (computed with the acquisition, one visibility evaluation),
    and at t = 0 those at the initial true state: checked against the sensor module's own
    ``diagnostics`` evaluated at the recorded true state of each acquisition step."""
    import jax

    from urbannav.config import scenario_from_dict
    from urbannav.sensors.noise_params import noise_params
    from urbannav.sensors.types import gnss as gnss_type
    from urbannav.sim.setup import build_model

    d = scenario(
        {"gnss": {"type": "gnss", "nlos": "reflect", "constellations": ["gps", "galileo"]}},
        city={"preset": "high-canyon"},
        duration_s=3.0,
        runs=2,
    )
    d["output"]["record_every_steps"] = 10
    ds = run_dict(d, tmp_path, "diag")
    inst = next(i for i in build_model(scenario_from_dict(d)).suite if i.name == "gnss")
    npar = noise_params(inst, np.float64)
    t = ds.time.values
    names = ["sats_received", "sats_nlos", "hdop", "pdop", "fix"]
    rec = np.stack([ds[f"gnss_{n}"].values for n in names], -1)  # (run, time, 5)
    truth = ds.truth.values
    dt = 0.01
    # the acquisitions: 1 Hz at t = 1, 2, 3 s; the latest one at or before each record
    last = np.floor(t + 1e-9)
    for a in np.unique(last):
        j_a = int(np.argmin(np.abs(t - a)))
        k = round(a / dt)

        def at(x, k=k):
            return jax.numpy.stack(gnss_type.diagnostics(inst, x, None, k, np.float64, npar))

        want = np.asarray(jax.vmap(at)(jax.numpy.asarray(truth[:, j_a])))  # (run, 5)
        for j in np.flatnonzero(last == a):
            np.testing.assert_array_equal(rec[:, j, [0, 1, 4]], want[:, [0, 1, 4]])  # counts
            np.testing.assert_allclose(rec[:, j, 2:4], want[:, 2:4], rtol=1e-9)  # DOP
    # the receiver is in the canyon: fewer than all 13+ satellites, some reflected
    assert rec[..., 0].max() < 16 and rec[..., 1].max() >= 1
