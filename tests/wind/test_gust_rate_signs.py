"""The signs of the rotational gusts, end to end (issue 29): generator x dynamics x kinematics.

Independent truth, from first principles. Body axes x forward, y right, z down; the aircraft
flies through a frozen gust field along +x at airspeed ``V``, so a point ``x_b`` ahead of the
CG meets now the air the CG meets ``x_b / V`` later: ``d/dx = (1/V) d/dt`` of the CG's record.

(a) Generator. MIL-F-8785C defines ``q_g = d w_g / dx``, ``r_g = - d v_g / dx``; with
    ``d/dx = (1/V) d/dt`` the ratio of the transfer functions (from the state space's A, B, C,
    solved here) tends to ``+ j omega / V`` (q) and ``- j omega / V`` (r) at low frequency, and
    in the discrete generator's impulse response ``q_g ~ + (1/V) dw_g/dt``, ``r_g ~ - (1/V)
    dv_g/dt`` once the short lag (``4b / (pi V)``, ``3b / (pi V)``) has settled.
(b) Dynamics. Only the aerodynamic moments feed ``q_dot`` through ``q`` (the gyroscopic terms
    ``g5 p r - g6 (p^2 - r^2)`` carry no ``q``), and with ``q = 0`` only they feed ``p_dot`` and
    ``r_dot`` through ``p`` and ``r`` (``g1 p q - g2 q r``, ``g7 p q - g1 q r`` vanish). So a
    gust ``(p_g, q_g, r_g)`` enters the rate terms as ``p + s_p p_g``, ``q + s_q q_g``,
    ``r + s_r r_g`` where shifting the inertial rate by ``s p_g`` (no gust) gives the same
    angular acceleration; ``s`` is measured.
(c) Kinematics (``numpy.cross``). The air-relative velocity at ``r_b = (x_b, 0, 0)`` is
    ``v + omega x r_b - (v_gust + x_b d v_gust / dx)``; its change from the CG equals that of a
    rigid rotation ``omega_eff x r_b``: ``omega_eff = (., q + dw_g/dx, r - dv_g/dx)`` (and
    ``p - dw_g/dy`` from ``r_b = (0, y_b, 0)``). The product of (a) and (b) must give these.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.vehicle import dynamics, params, trim
from urbannav.wind import dryden

V = 30.0
ALT_M = 150.0  # L_w = 150 m: the gusts' time scale L/V = 5 s >> the lags (about 0.1 s)
DT = 0.01


@pytest.fixture(scope="module")
def ac():
    return params.aircraft()


@pytest.fixture(scope="module")
def gusts(ac):
    return dryden.low_altitude(ALT_M, 30 * dryden.KT, V, float(ac.b_m))


def _effective_rates(grad_w_x, grad_v_x, grad_w_y, pqr=(0.0, 0.0, 0.0)):
    """Kinematics (c): the rigid-body rates that give the air-relative velocity field near the CG
    in a frozen gust field with the given gradients (body axes), by ``numpy.cross``."""
    omega = np.asarray(pqr, float)

    def rel(r_b):  # air-relative velocity of the point r_b (the CG's own velocity cancels)
        gust = np.array([0.0, grad_v_x * r_b[0], grad_w_x * r_b[0] + grad_w_y * r_b[1]])
        return np.cross(omega, r_b) - gust

    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    # omega_eff x ex = (0, r, -q); omega_eff x ey = (-r, 0, p)
    d_x, d_y = rel(ex), rel(ey)
    return d_y[2], -d_x[2], d_x[1]  # p_eff, q_eff, r_eff


def test_frozen_field_kinematics_by_cross_product():
    """(c) alone: q_eff = q + dw_g/dx, r_eff = r - dv_g/dx, p_eff = p - dw_g/dy."""
    p, q, r = _effective_rates(0.3, -0.2, 0.1, pqr=(1.0, 2.0, 3.0))
    assert (p, q, r) == pytest.approx((1.0 - 0.1, 2.0 + 0.3, 3.0 + 0.2), rel=1e-15)


def _ratio_low_freq(gusts):
    """``H_q / H_w`` and ``H_r / H_v`` at a low frequency, divided by ``j omega / V``: the
    transfer functions ``C (sI - A)^-1 B`` from :func:`dryden.state_space`'s matrices."""
    A, B, C = dryden.state_space(gusts)
    i_u, i_v, i_w, i_p, i_q, i_r = (dryden.OUTPUTS.index(n) for n in "uvwpqr")
    omega = 1e-3 * V / gusts.L_w
    H = C @ np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, B)
    jw = 1j * omega / V
    col_v = int(np.argmax(np.abs(H[i_v])))  # the noise stream that drives v_g
    col_w = int(np.argmax(np.abs(H[i_w])))
    return H[i_q, col_w] / H[i_w, col_w] / jw, H[i_r, col_v] / H[i_v, col_v] / jw


def test_generator_q_g_is_plus_dwg_dx_and_r_g_minus_dvg_dx(gusts):
    """(a), continuous: H_q/H_w -> +j omega/V, H_r/H_v -> -j omega/V (to 1e-3 at omega L_w/V =
    1e-3; the lags add an imaginary part ~ omega tau)."""
    kq, kr = _ratio_low_freq(gusts)
    assert kq == pytest.approx(1.0, abs=1e-3)
    assert kr == pytest.approx(-1.0, abs=1e-3)


def _impulse_regression(gusts):
    """(a), discrete: the impulse response of :func:`dryden.make_discrete`'s generator (no noise,
    ``x_{k+1} = Phi x_k`` through :func:`dryden.advance_with`, outputs by :func:`dryden.outputs`)
    from the state a unit impulse of each stream leaves (``B`` column); least-squares slope of
    q_g on ``(1/V) dw_g/dt`` and of r_g on ``(1/V) dv_g/dt`` over 1..20 s (lags settled)."""
    A, B, _ = dryden.state_space(gusts)
    d = dryden.make_discrete(gusts, DT, jnp.float64)
    n = int(20.0 / DT)
    zero = jnp.zeros(dryden.N_STATE)
    slopes = []
    for out_lin, out_ang in (("w", "q"), ("v", "r")):
        i_lin, i_ang = dryden.OUTPUTS.index(out_lin), dryden.OUTPUTS.index(out_ang)
        Cn = np.asarray(d.C)
        col = int(np.argmax(np.abs(Cn[i_lin] @ B)))  # the stream that drives this gust
        x = jnp.asarray(B[:, col])
        ys = []
        for _ in range(n):
            ys.append(np.asarray(dryden.outputs(d, x)))
            x = dryden.advance_with(d, x, zero)
        ys = np.asarray(ys)
        lin_dx = np.gradient(ys[:, i_lin], DT) / V
        sel = slice(int(1.0 / DT), n - 1)
        a, g = lin_dx[sel], ys[sel, i_ang]
        slopes.append(float(a @ g / (a @ a)))
    return tuple(slopes)


def test_discrete_generator_impulse_response_signs(gusts):
    """(a), discrete: slope +1 (q_g vs dw_g/dx) and -1 (r_g vs dv_g/dx) within 0.1 (the lag's
    relative effect is about tau / (L/V) ~ 2 %)."""
    sq, sr = _impulse_regression(gusts)
    assert sq == pytest.approx(1.0, abs=0.1)
    assert sr == pytest.approx(-1.0, abs=0.1)


def _entry_signs(ac):
    """(b): the sign ``s`` with which each angular gust enters the aerodynamic rate terms,
    measured against a shift of the inertial rate with no gust (module docstring)."""
    level = trim.trim(ac, V, 0.0, 50.0)
    x = np.asarray(level.x, float).copy()
    x[9:12] = [0.15, 0.0, -0.1]  # q = 0: p_dot, r_dot see p, r through the aerodynamics only
    u = level.u
    dg = 0.05
    signs = {}
    for i, comp, out in ((9, 0, (9, 11)), (10, 1, (10,)), (11, 2, (9, 11))):
        g = np.zeros(3)
        g[comp] = dg
        f_g = np.asarray(dynamics.derivatives(x, u, ac, None, None, g))
        match = []
        for s in (+1.0, -1.0):
            xs = x.copy()
            xs[i] += s * dg
            f_s = np.asarray(dynamics.derivatives(xs, u, ac))
            match.append(np.allclose(f_g[list(out)], f_s[list(out)], rtol=1e-10, atol=1e-12))
        f0 = np.asarray(dynamics.derivatives(x, u, ac))
        assert not np.allclose(f_g[list(out)], f0[list(out)], rtol=1e-6)  # the gust acts
        assert sum(match) == 1, (comp, match)  # exactly one sign reproduces it
        signs["pqr"[comp]] = +1 if match[0] else -1
    return signs


def test_dynamics_aero_rates_are_air_relative_in_the_frozen_field(ac, gusts):
    """(c) = (a) x (b): with the generator's q_g = k_q dw_g/dx, r_g = k_r dv_g/dx (measured)
    and the dynamics' entry signs s (measured), the aerodynamic rates are ``q + s_q k_q
    dw_g/dx`` and ``r + s_r k_r dv_g/dx``; the kinematics demand ``q + dw_g/dx``,
    ``r - dv_g/dx``. p_g (its own stream, no measurable sign in the generator) is dw_g/dy by
    MIL-F-8785C's definition: the kinematics demand ``p - dw_g/dy``, s_p = -1."""
    kq, kr = (round(float(np.real(k))) for k in _ratio_low_freq(gusts))
    s = _entry_signs(ac)
    p_eff, q_eff, r_eff = _effective_rates(grad_w_x=1.0, grad_v_x=1.0, grad_w_y=1.0)
    assert s["q"] * kq == q_eff == 1.0, f"aero q sees q {s['q'] * kq:+d} dw_g/dx"
    assert s["r"] * kr == r_eff == -1.0, f"aero r sees r {s['r'] * kr:+d} dv_g/dx"
    assert s["p"] == p_eff == -1.0, f"aero p sees p {s['p']:+d} p_g"
