"""RINEX navigation files behind ``[sensors.<name>] almanac`` (issue 33): the jitted
propagation of the selected broadcast records (urbannav.gnss.orbits.sat_ecef) against the
independent NumPy user algorithm (urbannav.gnss.ephemeris.eph_ecef) and against published
positions, record selection, a resolved gnss sensor's sky against an elevation count done here
by hand, and malformed files through ``urbannav run`` (exit 2, one line, nothing written).

Published references (the records of tests/gnss/test_ephemeris_rinex.py): GPS PRN 20 of
B. W. Remondi's ``bc_velo.c`` (NGS 2004) at t = 86400 s of week 1124, and Galileo E11 at
173699.999 s of week 1886 (the Where software's test, checked there against gLAB).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city import generate
from urbannav.cli.main import main
from urbannav.errors import InputError
from urbannav.gnss import ephemeris as ephm
from urbannav.gnss.frames import DEFAULT_ORIGIN, utc_to_gps_seconds
from urbannav.gnss.navfile import EXAMPLE_RINEX, is_rinex, orbits_from_file, select_at_epoch
from urbannav.gnss.orbits import sat_ecef
from urbannav.gnss.rinex import read_rinex_nav
from urbannav.gnss.site import Site
from urbannav.sensors import acquisition as smodels
from urbannav.sensors.suite import SensorConfig, build_suite, resolve_suite

WEEK_SEC = 604800.0
FIELD = "sensors.gnss.almanac"
#: the example file's records: week 1865, toe 266400 s (02:00 GPST) and 273600 s (04:00)
TOE2 = 1865 * WEEK_SEC + 266400.0
EPOCH_UTC = "2015-10-07T03:00:00Z"  # GPST - UTC = 17 s in 2015

# Remondi's GPS PRN 20 record (RINEX 2.11) and the Galileo E11 record (RINEX 3.04), verbatim
# from tests/gnss/test_ephemeris_rinex.py, with their published ECEF positions (m)
RINEX2 = """\
     2.11           N: GPS NAV DATA                         RINEX VERSION / TYPE
urbannav            test                20260101 000000 UTC PGM / RUN BY / DATE
                                                            END OF HEADER
20 01  7 23  2  0  0.0 -.857324339449D-04 -.272848410532D-11  .000000000000D+00
     .200000000000D+02  .886875000000D+02  .465376527657D-08  .105827953357D+01
     .457651913166D-05  .223578442819D-02  .177137553692D-05  .515379589081D+04
     .936000000000D+05  .651925802231D-07  .164046615454D+01 -.856816768646D-07
     .961685061380D+00  .344968750000D+03  .206374037770D+01 -.856928551657D-08
     .342514267094D-09  .000000000000D+00  .112400000000D+04  .000000000000D+00
     .200000000000D+01  .000000000000D+00 -.651925802231D-08  .276000000000D+03
     .865800000000D+05  .000000000000D+00  .000000000000D+00  .000000000000D+00
"""
GPS_T = 1124 * WEEK_SEC + 86400.0
GPS_POS = np.array([-12611434.19782218519, -13413103.97797041226, 19062913.07357876760])
RINEX3_GAL = """\
     3.04           N: GNSS NAV DATA    E: GALILEO          RINEX VERSION / TYPE
urbannav            test                20260101 000000 UTC PGM / RUN BY / DATE
                                                            END OF HEADER
E11 2016 03 01 00 00 00 6.643886445090E-05 1.097077984014E-11 0.000000000000E+00
     3.200000000000E+01-3.243750000000E+01 3.015839907552E-09 2.397505637802E+00
    -1.462176442146E-06 3.306962316856E-04 8.240342140198E-06 5.440621692657E+03
     1.728000000000E+05 9.313225746155E-09-1.259905024101E+00 5.960464477539E-08
     9.679475503522E-01 1.663125000000E+02-6.590241211713E-01-5.572732126661E-09
     2.775115594704E-10 2.580000000000E+02 1.886000000000E+03 0.000000000000E+00
     3.120000000000E+00 0.000000000000E+00-2.328306436539E-08 0.000000000000E+00
     1.735000000000E+05
"""
GAL_T = 1886 * WEEK_SEC + 173699.999
GAL_POS = np.array([14067596.917149, 11368467.367032, 23441468.250584])

_jit_ecef = jax.jit(sat_ecef)


def test_example_file_is_detected_by_content_not_suffix(tmp_path):
    f = tmp_path / "brdc.txt"  # an almanac's suffix, a RINEX header
    f.write_text(EXAMPLE_RINEX.read_text())
    assert is_rinex(f) and is_rinex(EXAMPLE_RINEX)
    from urbannav.gnss.almanac import EXAMPLE_YUMA

    assert not is_rinex(EXAMPLE_YUMA)
    orb = orbits_from_file(f, TOE2 + 3600.0, field=FIELD)
    assert orb.a_m.shape == (31,)  # 32 PRNs, PRN 10 unhealthy in both records


@pytest.mark.parametrize("epoch_off_s", [0.8 * 3600.0, 2.6 * 3600.0])
def test_jitted_propagation_equals_numpy_broadcast_algorithm_over_2h(epoch_off_s):
    """Every selected record of the example file, jitted through the sensor's OrbitSet, vs
    ephemeris.eph_ecef of the same record, every 5 min over +-2 h: < 1 mm."""
    t0 = TOE2 + epoch_off_s
    orb = orbits_from_file(EXAMPLE_RINEX, t0, field=FIELD)
    sel = select_at_epoch(read_rinex_nav(EXAMPLE_RINEX), t0)
    # the rule: the nearest healthy toe (02:00 at 02:48, 04:00 at 04:36), PRN 13's only
    # record is the 02:00 one and PRN 25's the 04:00 one
    near = 266400.0 if epoch_off_s < 3600 * 1.5 else 273600.0
    want = {13: 266400.0, 25: 273600.0}
    assert all(toe == want.get(int(p), near) for p, toe in zip(sel.prn, sel.toe_s, strict=True))
    assert 10 not in sel.prn and len(sel.prn) == orb.a_m.shape[0]
    dt = np.arange(-7200.0, 7200.0 + 1, 300.0)
    got = np.asarray(_jit_ecef(orb, jnp.asarray(dt)))
    ref = ephm.eph_ecef(sel, t0 + dt)
    err = np.linalg.norm(got - ref, axis=-1)
    assert err.max() < 1e-3, err.max()
    # the corrections matter at this level: without Cuc/Cus the positions move by metres
    bare = orb._replace(cuc_rad=0 * orb.cuc_rad, cus_rad=0 * orb.cus_rad)
    moved = np.linalg.norm(np.asarray(_jit_ecef(bare, jnp.asarray(dt))) - ref, axis=-1)
    assert moved.max() > 1.0


@pytest.mark.parametrize("which", ["gps", "galileo"])
def test_jitted_propagation_matches_published_positions(tmp_path, which):
    """The published records read from RINEX, set up 30 min before the published instant and
    propagated 30 min by the jitted step: Remondi's 1e-4 m, the Galileo reference's 1 mm."""
    text, t, pos, tol = {"gps": (RINEX2, GPS_T, GPS_POS, 1e-4),
                         "galileo": (RINEX3_GAL, GAL_T, GAL_POS, 1e-3)}[which]  # fmt: skip
    f = tmp_path / "nav.rnx"
    f.write_text(text)
    orb = orbits_from_file(f, t - 1800.0, field=FIELD)
    got = np.asarray(_jit_ecef(orb, jnp.asarray(1800.0)))[0]
    np.testing.assert_allclose(got, pos, rtol=0, atol=tol)


def test_record_age_limit_and_health():
    """At most 4 h from the nearest healthy toe (inclusive); PRN 10 (health 63 in both records)
    never; PRN 13 has only the 02:00 record, PRN 25 only the 04:00 one."""
    eph = read_rinex_nav(EXAMPLE_RINEX)
    toe4 = TOE2 + 7200.0

    def prns(t):
        return set(select_at_epoch(eph, t).prn.tolist())

    every = set(range(1, 33)) - {10}
    assert prns(toe4 + 4 * 3600.0) == every - {13}  # exactly 4 h: kept
    assert prns(toe4 + 4 * 3600.0 + 1.0) == set()
    assert prns(TOE2 - 4 * 3600.0) == every - {25}
    assert prns(TOE2 - 4 * 3600.0 - 1.0) == set()
    assert prns(toe4 + 2.5 * 3600.0) == every - {13} and prns(TOE2 + 600.0) == every
    # a tie (03:00, 1 h from either record) goes to the later record
    tie = select_at_epoch(eph, TOE2 + 3600.0)
    assert set(tie.toe_gps_s[tie.prn != 13]) == {toe4}
    with pytest.raises(InputError) as ei:
        orbits_from_file(EXAMPLE_RINEX, toe4 + 4 * 3600.0 + 60.0, field=FIELD)
    assert FIELD in ei.value.one_line() and "4 h" in ei.value.one_line()


def _enu_elevation_deg(sat_ecef_m, lat_deg, lon_deg, h_m):
    """Independent: WGS-84 geodetic -> ECEF and the local-up elevation (NumPy, by hand)."""
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    rx = np.array([(n + h_m) * math.cos(lat) * math.cos(lon),
                   (n + h_m) * math.cos(lat) * math.sin(lon),
                   (n * (1 - e2) + h_m) * math.sin(lat)])  # fmt: skip
    up = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    d = sat_ecef_m - rx
    return np.degrees(np.arcsin(d @ up / np.linalg.norm(d, axis=-1)))


def test_scenario_sensor_with_rinex_almanac_sees_the_sky():
    """build_suite + resolve_suite with a city and a site (as sim.setup.build_model does):
    the sensor's satellites above the horizon at t = 0 and t = 60 s equal a count from
    eph_ecef and a hand-made elevation, and are a plausible 4..14."""
    dt = 0.01
    cfg = SensorConfig(name="gnss", type="gnss", almanac=str(EXAMPLE_RINEX), mask_deg=0.0,
                       max_sats=64)  # fmt: skip
    site = Site(DEFAULT_ORIGIN, EPOCH_UTC, dt)
    inst = resolve_suite(build_suite([cfg], dt), generate.open_space(), site)["gnss"]
    assert inst.extra.bound.orbits.a_m.shape == (31,)
    t0 = utc_to_gps_seconds(EPOCH_UTC)
    sel = select_at_epoch(read_rinex_nav(EXAMPLE_RINEX), t0)
    h = 100.0
    x = jnp.zeros(12).at[2].set(h)
    names = smodels.diagnostic_names(inst)
    for k in (0, 6000):
        diag = smodels.diagnostics(inst, x, smodels.make_env(1, 3), k, jnp.float64)
        got = dict(zip(names, [float(v) for v in diag], strict=True))
        el = _enu_elevation_deg(ephm.eph_ecef(sel, t0 + k * dt), *DEFAULT_ORIGIN[:2],
                                DEFAULT_ORIGIN[2] + h)  # fmt: skip
        assert np.min(np.abs(el)) > 0.05  # no satellite on the horizon at these instants
        assert got["sats_received"] == np.sum(el > 0.0)
        assert 4 <= got["sats_received"] <= 14 and got["fix"] == 1.0


BASE = """
name = "t"
[city]
preset = "high-canyon"
[guidance]
profile = "centreline"
alt_m = 50.0
[sensors.ahrs]
type = "ahrs"
[sensors.gnss]
type = "gnss"
almanac = "{alm}"
[montecarlo]
runs = 2
duration_s = 1.0
epoch = "{epoch}"
"""


def _cut(text: str, n_body_lines: int) -> str:
    lines = text.splitlines()
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    return "\n".join(lines[: end + 1 + n_body_lines]) + "\n"


GLONASS_ONLY = """\
     3.04           N: GNSS NAV DATA    R: GLONASS          RINEX VERSION / TYPE
urbannav            test                20260101 000000 UTC PGM / RUN BY / DATE
                                                            END OF HEADER
R01 2015 10 07 02 15 00 7.305294275284E-06 0.000000000000E+00 2.664000000000E+05
     2.389345214844E+03-2.536121368408E+00 9.313225746155E-10 0.000000000000E+00
     1.187063574219E+04 1.336950302124E+00-2.793967723846E-09 1.000000000000E+00
     2.094355468750E+04 9.255056381226E-01-1.862645149231E-09 0.000000000000E+00
"""


@pytest.mark.parametrize(
    "name, make, expect",
    [
        ("trunc.15n", lambda t: _cut(t, 8 + 4), "incomplete record"),
        ("header.15n", lambda t: _cut(t, 0), "no GPS or Galileo ephemeris record"),
        ("label.15n", lambda t: t.replace("RINEX VERSION / TYPE", "RINEX VERSION / TYPO"),
         "not a readable RINEX navigation file"),
        ("obs.15n", lambda t: t.replace("NAVIGATION DATA", "OBSERVATION DATA"),
         "not a readable RINEX navigation file"),
        ("glonass.rnx", lambda t: GLONASS_ONLY, "no GPS or Galileo ephemeris record"),
        ("stale.15n", lambda t: t, "no healthy GPS or Galileo ephemeris within 4 h"),
    ],
)  # fmt: skip
def test_malformed_rinex_via_run_exit_2_one_line_nothing_written(
    tmp_path, capsys, name, make, expect
):
    bad = tmp_path / name
    bad.write_text(make(EXAMPLE_RINEX.read_text()))
    epoch = "2015-10-08T03:00:00Z" if name.startswith("stale") else EPOCH_UTC
    f = tmp_path / "s.toml"
    f.write_text(BASE.format(alm=bad, epoch=epoch))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as ex:
        main(["run", str(f), "-o", str(out)])
    err = capsys.readouterr().err
    assert ex.value.code == 2, err
    assert len(err.strip().splitlines()) == 1 and not out.exists(), err
    assert err.startswith(f"error: {bad}: {FIELD}") and expect in err, err
