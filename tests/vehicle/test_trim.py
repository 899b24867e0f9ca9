"""Trim: residual, the paper's Table 8 state, failures with clear messages."""

import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.states import ALPHA, BETA, PHI, THETA
from urbannav.vehicle import dynamics, trim


def test_level_trim_matches_table8(ac, level):
    x, u = level.x, level.u
    assert x.shape == (12,) and u.shape == (4,)
    assert abs(x[ALPHA] - 0.0893) < 0.002
    assert abs(x[THETA] - 0.0893) < 0.002
    assert x[THETA] == pytest.approx(x[ALPHA], abs=1e-12)  # level: gamma = 0
    assert abs(x[BETA]) < 1e-12 and x[PHI] == 0.0
    res = np.asarray(trim.trim_residual(ac, x, u))
    assert np.max(np.abs(res)) < 1e-8
    f = np.asarray(dynamics.derivatives(x, u, ac))
    assert f[0] == pytest.approx(30.0, rel=1e-9)  # flies north at V
    assert abs(f[1]) < 1e-8 and abs(f[2]) < 1e-8
    assert np.max(np.abs(f[3:])) < 1e-8


@pytest.mark.parametrize("gamma_deg", [-3.0, 5.0, 12.0])
def test_climb_and_descent_trims(ac, gamma_deg):
    g = np.radians(gamma_deg)
    tr = trim.trim(ac, 30.0, g, 75.0)
    res = np.asarray(trim.trim_residual(ac, tr.x, tr.u, g))
    assert np.max(np.abs(res)) < 1e-8
    assert tr.x[THETA] - tr.x[ALPHA] == pytest.approx(g, abs=1e-10)
    f = np.asarray(dynamics.derivatives(tr.x, tr.u, ac))
    assert f[2] == pytest.approx(30.0 * np.sin(g), abs=1e-8)
    # force balance along the path (closed form): F_T cos(alpha) = D + m g sin(gamma)
    a, de = tr.x[ALPHA], tr.u[1]
    qbar_s = 0.5 * ac.rho_kgm3 * 900.0 * ac.S_m2
    drag = qbar_s * (ac.CD0 + ac.CD_alpha * a + ac.CD_delta_e * de)
    assert tr.u[3] * np.cos(a) == pytest.approx(drag + ac.mass_kg * ac.g_mps2 * np.sin(g), rel=1e-9)


def test_no_trim_below_stall(ac):
    with pytest.raises(InputError) as err:
        trim.trim(ac, 10.0)
    assert "stall" in err.value.message
    assert err.value.field == "trim.airspeed_mps"


def test_no_trim_beyond_thrust(ac):
    with pytest.raises(InputError) as err:
        trim.trim(ac, 30.0, np.radians(40.0))
    assert "F_T" in err.value.message


@pytest.mark.parametrize("v", [0.0, -5.0, float("nan")])
def test_bad_airspeed(ac, v):
    with pytest.raises(InputError):
        trim.trim(ac, v)


def test_stall_speed_closed_form(ac):
    # CL_max of the blended curve lies near alpha0 on the linear branch
    vs = trim.stall_speed_mps(ac)
    cl_lin_max = ac.CL0 + ac.CL_alpha * ac.alpha0_rad
    v_lin = np.sqrt(2 * ac.mass_kg * ac.g_mps2 / (ac.rho_kgm3 * ac.S_m2 * cl_lin_max))
    assert v_lin * 0.95 < vs < v_lin * 1.1
