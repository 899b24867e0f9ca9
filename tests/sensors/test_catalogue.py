"""The catalogue holds the paper's printed values (Tables 1, 4, 5, 6, A1)."""

import math

import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.sensors import catalogue
from urbannav.states import STATE_INDEX

DEG = math.pi / 180


def test_types_and_table1_states():
    assert catalogue.sensor_types() == (
        "gps",
        "ahrs",
        "ads",
        "imu",
        "vision",
        "lte",
        "gps_imu",
        "ads_imu",
        "range",  # not in the paper: ranges to beacons (nonlinear h)
        "gnss",  # not in the paper: GNSS from the city's geometry (issue 13)
        "baro",  # not in the paper: barometer with a drifting bias (issue 32)
        "magnetometer",  # not in the paper: heading with hard iron and disturbances (issue 32)
        "inertial",  # not in the paper: strapdown IMU samples for the INS (issue 32)
        "gnss_velocity",  # not in the paper: ground velocity from Doppler (issue 32)
    )
    table1 = {
        "gps": ("x_N", "x_E", "h", "V_T"),
        "ahrs": ("phi", "theta", "psi", "p", "q", "r"),
        "vision": ("V_T",),
        "ads": ("h", "V_T", "alpha", "beta"),
        "lte": ("x_N", "x_E"),
        "gps_imu": ("x_N", "x_E", "h", "V_T", "phi", "theta", "psi", "p", "q", "r"),
        "ads_imu": ("V_T", "alpha", "beta", "phi", "theta", "psi", "p", "q", "r"),
    }
    for t, states in table1.items():
        d = catalogue.defaults(t)
        assert d.states == states
        assert d.idx == tuple(STATE_INDEX[s] for s in states)


@pytest.mark.parametrize(
    "t, rate, delay",
    [("gps", 1, 0.1), ("vision", 6.67, 0.15), ("ahrs", 100, 0), ("ads", 50, 0), ("lte", 0.25, 4)],
)
def test_table4_rates_delays(t, rate, delay):
    d = catalogue.defaults(t)
    assert d.rate_hz == rate and d.delay_s == delay


def test_table4_noise_in_si():
    ahrs = catalogue.defaults("ahrs").sigma
    for s, v in {"phi": 2.71, "theta": 1.65, "psi": 8.27, "p": 0.6, "q": 0.6, "r": 0.6}.items():
        np.testing.assert_allclose(ahrs[s], np.full((3, 3), v * DEG), rtol=1e-15)
    ads = catalogue.defaults("ads").sigma
    np.testing.assert_allclose(ads["h"], 1.5)
    np.testing.assert_allclose(ads["V_T"], 1.0)
    np.testing.assert_allclose(ads["alpha"], DEG)
    np.testing.assert_allclose(ads["beta"], DEG)


def test_table5_gps():
    gps = catalogue.defaults("gps").sigma
    horiz = [[3.67] * 3, [6.96, 6.45, 5.68], [10.25, 9.23, 7.69]]
    vert = [[7.2] * 3, [19.59, 17.99, 15.60], [31.98, 28.78, 23.99]]
    np.testing.assert_array_equal(gps["x_N"], horiz)
    np.testing.assert_array_equal(gps["x_E"], horiz)
    np.testing.assert_array_equal(gps["h"], vert)
    np.testing.assert_array_equal(gps["V_T"], np.full((3, 3), 0.1))  # Table A1 [38]
    assert gps["h"][2, 0] == 31.98 and gps["x_N"][2, 0] == 10.25


def test_table6_lte():
    lte = catalogue.defaults("lte").sigma
    expect = [[4.38] * 3, [4.38, 3.48, 4.38], [6.26, 4.38, 6.26]]
    np.testing.assert_array_equal(lte["x_N"], expect)
    np.testing.assert_array_equal(lte["x_E"], expect)


def test_survey_names_unique_and_resolvable():
    entries = catalogue.survey()
    names = [e.name for e in entries]
    assert len(names) == len(set(names)) and len(names) >= 25
    assert catalogue.survey_value("a1.gps.vt.langelaan2011", "V_T") == 0.1
    assert catalogue.survey_value("a1.imu.rates.beard2007", "q") == pytest.approx(0.29 * DEG)
    assert catalogue.survey_value("a1.gps_imu.pos.nemra2010", "x_E") == 1.26
    for e in entries:
        assert e.ref.startswith("[")
        for s in e.values:
            assert s in STATE_INDEX
            assert catalogue.survey_value(e.name, s) > 0


def test_unknown_names_raise_input_error():
    with pytest.raises(InputError) as ei:
        catalogue.defaults("sonar")
    assert ei.value.field == "type"
    with pytest.raises(InputError):
        catalogue.survey_value("a1.nope", "h")
    with pytest.raises(InputError):
        catalogue.survey_value("a1.ads.h.aeroprobe2014", "V_T")


def test_camera_px4flow():
    cam = catalogue.camera()
    assert (cam.pixel_sigma, cam.focal_length_mm, cam.pixel_pitch_um, cam.resolution_px) == (
        4.54,
        16.0,
        24.0,
        752,
    )
