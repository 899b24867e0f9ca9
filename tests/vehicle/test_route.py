"""Waypoint routes (``profile = "route"``): geometry, consistency of the commanded state, and
tracking on the nonlinear model with perfect state feedback (Eq. 3 fed the true state).

Stated bounds (measured values in docs/routes.md): straight legs |cross-track| < 0.1 m after
the first 2 s; turns: flown bank <= bank_max_deg, |cross-track| < 0.05 m, |h - h_cmd| < 0.5 m.
"""

import math

import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.states import PHI, XE, XN, H
from urbannav.vehicle import path as vpath
from urbannav.vehicle import route as rt

DT = 0.01
BANK = 30.0
WPTS = np.array([[5.0, 0.0], [400.0, 0.0], [400.0, 400.0], [0.0, 800.0]])


@pytest.fixture(scope="module")
def flown(ac, closed_loop):
    r = rt.make_route(
        WPTS, [50.0, 60.0, 50.0], params=ac, airspeed_mps=30.0, bank_max_deg=BANK,
        roll_rate_max_dps=45.0, climb_max_deg=6.0,
    )  # fmt: skip
    n = int(r.duration_s() / DT)
    plan = rt.plan_route(r, ac, n_steps=n, dt_s=DT)
    x0 = plan.x_cmd[0].copy()
    x0[XE] += 0.5  # start half a metre off the line: a start transient
    xs, us = closed_loop(plan, x0, DT)
    return r, plan, xs[:n], us


def test_geometry_fillets_and_radius(ac, flown):
    r, plan, _, _ = flown
    fil = [p.fillet for p in r.path.pieces if p.kind == "fillet"]
    assert len(fil) == 2
    R_min = vpath.min_turn_radius_m(30.0, math.radians(BANK), ac.g_mps2)
    assert R_min == pytest.approx(900.0 / (9.81 * math.tan(math.radians(30.0))), rel=1e-3)
    for f in fil:
        assert f.radius_m >= R_min  # never tighter than the bank limit
        assert abs(math.degrees(f.theta(f.length_m))) == pytest.approx(
            abs(math.degrees(f.delta_rad))
        )
    # the path is continuous (position and course) and ends on the last leg's line
    s = np.linspace(0.0, r.length_m, 20001)
    pos, chi, kap = r.path.evaluate(s)
    step = np.hypot(*np.diff(pos, axis=0).T)
    assert np.max(np.abs(step - np.diff(s))) < 1e-3
    assert np.max(np.abs(np.diff(np.unwrap(chi)))) < 1e-3
    d = WPTS[3] - WPTS[2]
    cross = (pos[-1, 0] - WPTS[2, 0]) * d[1] - (pos[-1, 1] - WPTS[2, 1]) * d[0]
    assert abs(cross) / np.hypot(*d) < 1e-6
    # curvature continuous (the bank command has no step): per 0.064 m at most 1.5 kappa_p
    # ds / L_t ~ 2e-5, where a circular fillet would step by kappa_p ~ 6e-3
    assert np.max(np.abs(np.diff(kap))) < 5e-5
    assert np.max(np.abs(kap)) > 5e-3


def test_commands_are_consistent(flown):
    r, plan, _, _ = flown
    c = plan.x_cmd
    assert plan.x_cmd.shape[1] == 12 and plan.u_ff.shape[1] == 4 and plan.K.shape[1:] == (4, 12)
    # speed along the commanded track is V cos(gamma); heading rate matches r, q in the turn
    v = np.hypot(*np.diff(c[:, :2], axis=0).T) / DT
    gam = c[:-1, 7] - c[:-1, 4]
    assert np.max(np.abs(v - 30.0 * np.cos(gam))) < 0.02
    psi_dot = np.diff(c[:, 8]) / DT
    model = (c[:-1, 10] * np.sin(c[:-1, PHI]) + c[:-1, 11] * np.cos(c[:-1, PHI])) / np.cos(
        c[:-1, 7]
    )
    assert np.max(np.abs(psi_dot - model)) < 0.02  # rad/s; measured 0.011 at a ramp start
    # planned bank within the limit, and reaching it in the tightest turn
    assert np.degrees(np.max(np.abs(c[:, PHI]))) <= BANK
    assert np.degrees(np.max(np.abs(c[:, PHI]))) == pytest.approx(
        BANK - vpath.BANK_MARGIN_DEG, abs=0.05
    )
    # the gain acts on the cross-track error: K_N / K_E = -tan(chi) on the eastbound leg
    k = np.argmin(np.abs(c[:, XN] - 400.0) + np.abs(c[:, XE] - 200.0))
    assert abs(plan.K[k, 0, XN]) > 1e-3 and abs(plan.K[k, 0, XE]) < 1e-6


def test_tracking_straight_and_turns(ac, flown):
    """Measured (this route, 30 m/s, 30 deg): straight < 0.01 m after 2 s, turns < 0.01 m,
    bank <= 29.52 deg, |h - h_cmd| < 0.01 m (docs/routes.md)."""
    r, plan, xs, us = flown
    ct = rt.cross_track_m(r, xs[:, :2])
    _, _, kap = r.path.evaluate(r.distance_at(np.arange(len(xs)) * DT))
    straight = (np.abs(kap) < 1e-12) & (np.arange(len(xs)) * DT > 2.0)
    turn = np.abs(kap) > 1e-12
    assert straight.sum() > 1000 and turn.sum() > 500
    assert np.max(np.abs(ct[straight])) < 0.1
    assert np.max(np.abs(ct[turn])) < 0.05
    assert np.degrees(np.max(np.abs(xs[:, PHI]))) <= BANK
    assert np.max(np.abs(xs[:, H] - plan.x_cmd[:, H])) < 0.5
    assert np.max(np.abs(xs[:, 3] - 30.0)) < 0.1
    # it worked for it: the start offset was removed by the loop
    assert abs(ct[0]) == pytest.approx(0.5, abs=1e-6)
    lo = np.array([-ac.delta_a_max_rad, -ac.delta_e_max_rad, -ac.delta_r_max_rad, ac.thrust_min_n])
    hi = np.array([ac.delta_a_max_rad, ac.delta_e_max_rad, ac.delta_r_max_rad, ac.thrust_max_n])
    assert np.all(us >= lo - 1e-12) and np.all(us <= hi + 1e-12)


def test_kappa_at_bank_matches_body_roll(ac):
    k = rt.kappa_at_bank(ac, 30.0, math.radians(40.0))
    y, res = rt._solve_nodes(ac, 30.0, 50.0, 0.0, k * 30.0, np.zeros((1, 7)),
                             rt._y_guess(ac, 30.0, 0.0, k * 30.0)[None])  # fmt: skip
    assert res[0] < 1e-9
    assert math.degrees(y[0, 1]) == pytest.approx(40.0, abs=1e-6)
    # coordinated: q = chi_dot sin(phi) cos(theta), r = chi_dot cos(phi) cos(theta)
    w = k * 30.0
    assert y[0, 5] == pytest.approx(w * math.sin(y[0, 1]) * math.cos(y[0, 2]), rel=1e-6)
    assert y[0, 6] == pytest.approx(w * math.cos(y[0, 1]) * math.cos(y[0, 2]), rel=1e-6)


@pytest.mark.parametrize(
    "wpts, alts, field, words",
    [
        (np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]), [50, 50], "guidance.waypoints[",
         "no room for a fillet"),
        (np.array([[0.0, 0.0], [np.nan, 0.0]]), [50], "guidance.waypoints[1]", "finite"),
        (np.array([[0.0, 0.0], [500.0, 0.0], [0.0, 1.0]]), [50, 50], "guidance.waypoints[1]",
         "deg"),
        (np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]), [50, 90], "guidance.waypoints[1]",
         "altitude change"),
    ],
)  # fmt: skip
def test_bad_routes(ac, wpts, alts, field, words):
    with pytest.raises(InputError) as ex:
        rt.make_route(wpts, alts, params=ac, airspeed_mps=30.0, bank_max_deg=BANK,
                      roll_rate_max_dps=45.0, climb_max_deg=5.0)  # fmt: skip
    assert ex.value.field.startswith(field)
    assert words in ex.value.message
