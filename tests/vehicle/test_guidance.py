"""Guidance plans and Eq. 3 on the nonlinear model with perfect state feedback."""

import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.states import ALPHA, PSI, THETA, XE, XN, H
from urbannav.states import Q as QI
from urbannav.vehicle import guidance

DT = 0.01
N = 2000  # 20 s, Table 7

# Table 8 initial true state (h per test)
TABLE8 = np.array([5.0, 0.0, 0.0, 30.0, 0.0893, 0.0003, 0.0003, 0.0893, 0.0005, 0, 0, 0])


@pytest.fixture(scope="module")
def sinusoids(ac):
    return {
        s: guidance.plan("sinusoid", params=ac, n_steps=N, dt_s=DT, alt_m=75.0, start=s)
        for s in ("up", "down")
    }


def test_centreline_recovers_from_offsets(ac, closed_loop):
    plan = guidance.plan("centreline", params=ac, n_steps=N, dt_s=DT, alt_m=50.0)
    assert plan.x_cmd.shape == (N, 12) and plan.u_ff.shape == (N, 4) and plan.K.shape == (N, 4, 12)
    assert np.all(plan.K[:, :, XN] == 0.0)
    x0 = TABLE8.copy()
    x0[H] = 50.0 + 1.0
    x0[XE] = 1.0
    xs, us = closed_loop(plan, x0, DT)
    assert abs(xs[-1, XE] - 0.0) < 0.2
    assert abs(xs[-1, H] - 50.0) < 0.2
    assert abs(xs[-1, 3] - 30.0) < 0.05
    # it had to work for it: the offsets were corrected by the loop, within the limits
    assert np.max(np.abs(xs[:, 6])) > 1e-3
    assert np.all(us[:, 3] <= ac.thrust_max_n) and np.all(us[:, 3] >= ac.thrust_min_n)
    # flew 600 m north
    assert xs[-1, XN] - x0[XN] == pytest.approx(600.0, rel=0.01)


def test_sinusoid_commands_are_consistent(ac, sinusoids):
    for start, sgn in (("up", 1.0), ("down", -1.0)):
        c = sinusoids[start].x_cmd
        s = c[:, XN] - 5.0
        np.testing.assert_allclose(c[:, H], 75.0 + sgn * 12.0 * np.sin(2 * np.pi * s / 340.0))
        # gamma = theta - alpha is the path slope, V_T held
        slope = np.gradient(c[:, H], s)
        np.testing.assert_allclose(
            (c[:, THETA] - c[:, ALPHA])[1:-1], np.arctan(slope)[1:-1], atol=2e-4
        )
        np.testing.assert_allclose(c[:, 3], 30.0)
        # ground speed V cos(gamma): distance flown
        ds = np.diff(s) / DT
        np.testing.assert_allclose(ds, 30.0 * np.cos(c[:-1, THETA] - c[:-1, ALPHA]), rtol=2e-3)
        # q = d theta / dt
        np.testing.assert_allclose(c[1:-1, QI], np.gradient(c[:, THETA], DT)[1:-1], atol=2e-4)
        assert sgn * (c[100, H] - 75.0) > 0.0  # "up" climbs first
        assert np.max(c[:, H]) - np.min(c[:, H]) == pytest.approx(24.0, abs=0.05)


@pytest.mark.parametrize("start", ["up", "down"])
def test_sinusoid_tracking(ac, closed_loop, sinusoids, start):
    """Stated errors: from the commanded state |h - h_cmd| < 0.01 m throughout; from the level
    Table 8 state, < 3.5 m in the first 5 s and < 0.01 m after."""
    plan = sinusoids[start]
    xs, us = closed_loop(plan, plan.x_cmd[0], DT)
    eh = xs[:N, H] - plan.x_cmd[:, H]
    assert np.max(np.abs(eh)) < 0.01
    assert np.max(np.abs(xs[:N, 3] - 30.0)) < 0.01
    assert np.max(np.abs(xs[:, XE])) < 1e-9
    x0 = TABLE8.copy()
    x0[H] = 75.0
    xs, us = closed_loop(plan, x0, DT)
    eh = xs[:N, H] - plan.x_cmd[:, H]
    assert np.max(np.abs(eh[:500])) < 3.5
    assert np.max(np.abs(eh[500:])) < 0.01
    assert np.max(np.abs(xs[:, XE])) < 0.05


def test_control_law_eq3_wraps_psi_and_saturates(ac):
    K = np.zeros((4, 12))
    K[0, PSI] = 1.0
    K[3, 3] = 100.0
    u_ff = np.array([0.0, -0.2, 0.0, 13.0])
    x_cmd = np.zeros(12)
    x_hat = np.zeros(12)
    x_cmd[PSI] = np.pi - 0.01
    x_hat[PSI] = -np.pi + 0.01
    u = np.asarray(guidance.control(x_cmd, u_ff, K, jnp.asarray(x_hat), ac))
    assert u[0] == pytest.approx(-0.02, abs=1e-12)  # not 2 pi - 0.02
    np.testing.assert_allclose(u[1:3], [-0.2, 0.0])
    x_cmd[3] = 10.0  # 1000 N requested
    u = np.asarray(guidance.control(x_cmd, u_ff, K, jnp.asarray(x_hat), ac))
    assert u[3] == ac.thrust_max_n
    assert guidance.control(x_cmd, u_ff, K, jnp.asarray(x_hat, jnp.float32), ac).dtype == (
        jnp.float32
    )


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"profile": "zigzag"}, "guidance.profile"),
        ({"start": "sideways"}, "guidance.start"),
        ({"n_steps": 0}, "guidance.n_steps"),
        ({"dt_s": -0.01}, "guidance.dt_s"),
        ({"amplitude_m": -1.0}, "guidance.amplitude_m"),
        ({"wavelength_m": 0.0}, "guidance.wavelength_m"),
        ({"airspeed_mps": 10.0}, "guidance.airspeed_mps"),
    ],
)
def test_plan_bad_input(ac, kw, field):
    args = {"profile": "centreline", "params": ac, "n_steps": 10, "dt_s": DT, "alt_m": 50.0}
    args.update(kw)
    with pytest.raises(InputError) as err:
        guidance.plan(args.pop("profile"), **args)
    assert err.value.field == field


def test_sinusoid_too_steep_is_refused(ac):
    with pytest.raises(InputError) as err:
        guidance.plan("sinusoid", params=ac, n_steps=10, dt_s=DT, alt_m=75.0, amplitude_m=30.0)
    assert "cannot be flown" in err.value.message and "F_T" in err.value.message
