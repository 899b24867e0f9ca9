"""Nominal constellations, YUMA/SEM files, and Keplerian propagation against hand computation."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from urbannav.errors import InputError
from urbannav.gnss import almanac as al
from urbannav.gnss.frames import MU_GPS_M3PS2, OMEGA_E_RADPS, utc_to_gps_seconds
from urbannav.gnss.orbits import orbit_set, sat_ecef


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def circular_ecef(raan_deg, u_deg, gha_rad, a_m, i_deg):
    """Independent closed form: r_ECEF = Rz(-GHA) Rz(RAAN) Rx(i) [a cos u, a sin u, 0]."""
    u = math.radians(u_deg)
    r = a_m * np.array([math.cos(u), math.sin(u), 0.0])
    return rz(-gha_rad) @ rz(math.radians(raan_deg)) @ rx(math.radians(i_deg)) @ r


@pytest.mark.parametrize("dt_s", [0.0, 3 * 3600.0 + 17.0, 86400.0 * 40 + 5000.0])
def test_nominal_gps_slots_match_circular_closed_form(dt_s):
    t0 = utc_to_gps_seconds(al.REF_EPOCH_UTC)
    epoch = "1993-07-01T00:00:00Z"
    alm = al.nominal_gps(epoch)
    assert alm.n_sats == 24
    orb = orbit_set(alm, t0)
    got = np.asarray(sat_ecef(orb, dt_s))
    n = math.sqrt(MU_GPS_M3PS2 / al.GPS_A_M**3)
    gha = math.radians(279.060) + OMEGA_E_RADPS * dt_s
    # slots A1, C3, F4 by hand from the SPS table
    for k, (raan, u0) in {0: (272.847, 268.126), 10: (32.847, 339.666),
                          23: (212.847, 135.346)}.items():  # fmt: skip
        ref = circular_ecef(raan, u0 + math.degrees(n * dt_s), gha, al.GPS_A_M, 55.0)
        np.testing.assert_allclose(got[k], ref, rtol=0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), al.GPS_A_M, rtol=1e-12)


def test_almanac_at_a_later_epoch_is_the_same_constellation():
    # the almanac written at epoch T, propagated to T, equals the reference one propagated to T
    t0 = utc_to_gps_seconds(al.REF_EPOCH_UTC)
    T = "2024-06-01T12:00:00Z"
    tT = utc_to_gps_seconds(T)
    a = np.asarray(sat_ecef(orbit_set(al.nominal_gps(T), tT), 120.0))
    b = np.asarray(sat_ecef(orbit_set(al.nominal_gps(al.REF_EPOCH_UTC), t0, check=False),
                            tT - t0 + 120.0))  # fmt: skip
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-3)


def test_galileo_walker_pattern():
    g = al.nominal_galileo("2024-06-01T00:00:00Z")
    assert g.n_sats == 24 and set(g.system) == {al.GALILEO}
    orb = orbit_set(g, utc_to_gps_seconds("2024-06-01T00:00:00Z"))
    x = np.asarray(sat_ecef(orb, 0.0))
    np.testing.assert_allclose(np.linalg.norm(x, axis=-1), al.GAL_A_M, rtol=1e-12)
    # inclination: each plane's normal (two of its satellites at one instant) vs the pole
    for k in range(3):
        h = np.cross(x[8 * k], x[8 * k + 2])
        assert abs(h[2] / np.linalg.norm(h) - math.cos(math.radians(56.0))) < 1e-12
        # all 8 satellites of the plane lie in it
        np.testing.assert_allclose(x[8 * k : 8 * k + 8] @ h / np.linalg.norm(h), 0.0, atol=1e-4)
    # in-plane spacing 45 deg: angle between consecutive satellites of plane 1
    c = np.sum(x[0] * x[1]) / al.GAL_A_M**2
    assert abs(math.degrees(math.acos(c)) - 45.0) < 1e-6


def test_eccentric_orbit_against_independent_kepler_solution():
    """IS-GPS-200 almanac algorithm vs perifocal closed form with brentq's Kepler root."""
    e, sqrt_a, i0, om_dot = 0.02, 5153.7, 0.96, -8.0e-9
    om0, w, m0, toa = 1.1, -0.7, 2.5, 319488.0
    alm = al._almanac(system=0, prn=[7], health=0, e=e, toa_s=toa, week=2316, i0_rad=i0,
                      omegadot_radps=om_dot, sqrt_a_sqrtm=sqrt_a, omega0_rad=om0, argp_rad=w,
                      m0_rad=m0, af0_s=0.0, af1_sps=0.0, mu_m3ps2=MU_GPS_M3PS2)  # fmt: skip
    t_epoch = 2316 * 604800.0 + toa - 7200.0
    orb = orbit_set(alm, t_epoch)
    a = sqrt_a**2
    n = math.sqrt(MU_GPS_M3PS2 / a**3)
    for t in (0.0, 5000.0, 30000.0):
        tk = t_epoch + t - (2316 * 604800.0 + toa)
        M = m0 + n * tk
        E = brentq(lambda E, M=M: E - e * math.sin(E) - M, M - 1, M + 1, xtol=1e-15)
        nu = 2 * math.atan2(math.sqrt(1 + e) * math.sin(E / 2), math.sqrt(1 - e) * math.cos(E / 2))
        r = a * (1 - e**2) / (1 + e * math.cos(nu))
        node = om0 + (om_dot - OMEGA_E_RADPS) * tk - OMEGA_E_RADPS * toa
        ref = rz(node) @ rx(i0) @ rz(w) @ np.array([r * math.cos(nu), r * math.sin(nu), 0.0])
        np.testing.assert_allclose(np.asarray(sat_ecef(orb, t))[0], ref, rtol=0, atol=1e-4)


def test_yuma_round_trip_and_shipped_example(tmp_path):
    alm = al.combine(al.nominal_gps("2024-06-01T12:00:00Z"))
    p = tmp_path / "x.alm"
    al.write_yuma(alm, p)
    back = al.read_yuma(p)
    for f in al.Almanac._fields:
        np.testing.assert_allclose(getattr(back, f), getattr(alm, f), rtol=1e-9, atol=1e-9)
    ex = al.read_yuma(al.EXAMPLE_YUMA)
    assert ex.n_sats == 24
    t = utc_to_gps_seconds("2024-06-01T12:00:00Z")
    np.testing.assert_allclose(np.asarray(sat_ecef(orbit_set(ex, t), 0.0)),
                               np.asarray(sat_ecef(orbit_set(alm, t), 0.0)), atol=1e-3)  # fmt: skip


def _corrupt(tmp_path, old, new):
    text = al.EXAMPLE_YUMA.read_text()
    assert old in text
    p = tmp_path / "bad.alm"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "old, new, field",
    [("Eccentricity:               0.0000000000E+00", "Eccentricity:    zero", "Eccentricity"),
     ("Eccentricity:               0.0000000000E+00", "Eccentricity:    nan", "Eccentricity"),
     ("Eccentricity:               0.0000000000E+00", "Eccentricity:    0.9", "e"),
     ("SQRT(A)  (m 1/2):           5153.", "SQRT(A)  (m 1/2):           153.", "sqrt_a"),
     ("Mean Anom(rad):", "Mean Anm(rad):", "Mean Anm"),
     ("Health:                     000\n", "", "health")],
)  # fmt: skip
def test_malformed_yuma_names_file_line_and_field(tmp_path, old, new, field):
    p = _corrupt(tmp_path, old, new)
    with pytest.raises(InputError) as ei:
        al.read_yuma(p)
    err = ei.value
    assert err.file == str(p)
    assert err.field.startswith("line ") and field in err.field
    line = int(err.field.split()[1].rstrip(":"))
    assert 1 <= line <= len(p.read_text().splitlines())
    assert err.one_line().startswith(f"error: {p}: line ")


def test_yuma_missing_file_and_empty(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        al.read_yuma(tmp_path / "none.alm")
    (tmp_path / "e.alm").write_text("\n\n")
    with pytest.raises(InputError, match="no almanac records"):
        al.read_yuma(tmp_path / "e.alm")


SEM = """2 TEST.AL3
 292 405504

1
63
0
 5.22136688232422E-03 -1.79901123046875E-03 -2.49546681879252E-09
 5.15362255859375E+03 -5.11315077543259E-01  2.27105951309204E-01
 3.27337145805359E-01  4.27722930908203E-05  0.00000000000000E+00
0
11

2
61
0
 1.55200958251953E-02  1.20391845703125E-02 -2.59640184207819E-09
 5.15360351562500E+03 -5.23069143295288E-01 -3.02484631538391E-01
 7.20571517944336E-01 -1.57356262207031E-04 -3.63797880709171E-12
0
11
"""


def test_sem_parser_units(tmp_path):
    p = tmp_path / "a.al3"
    p.write_text(SEM)
    alm = al.read_almanac(p, near_week=2316)
    assert list(alm.prn) == [1, 2]
    assert alm.week[0] == 292 + 2048
    np.testing.assert_allclose(alm.i0_rad[0], (0.30 - 1.79901123046875e-03) * math.pi)
    np.testing.assert_allclose(alm.omega0_rad[1], -5.23069143295288e-01 * math.pi)
    np.testing.assert_allclose(alm.sqrt_a_sqrtm[1], 5153.603515625)
    p.write_text(SEM.replace("5.15360351562500E+03", "x5.1"))
    with pytest.raises(InputError) as ei:
        al.read_sem(p)
    assert ei.value.file == str(p) and ei.value.field == "line 17: sqrtA"


def test_epoch_far_from_almanac_is_refused():
    alm = al.read_yuma(al.EXAMPLE_YUMA)
    with pytest.raises(InputError) as ei:
        orbit_set(alm, utc_to_gps_seconds("2026-06-01T00:00:00Z"), file="x.alm")
    assert ei.value.field == "epoch" and ei.value.file == "x.alm"
    with pytest.raises(InputError):
        al.constellation("glonass")
