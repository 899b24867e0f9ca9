"""Linearisation and LQR: finite differences, python-control, stability, Table C1 signs."""

import control
import numpy as np
import pytest

from urbannav.states import FEEDBACK_STATES, XN
from urbannav.vehicle import dynamics, lqr


@pytest.fixture(scope="module")
def lin(ac, level):
    return lqr.linearise(ac, level.x, level.u)


def test_jacobians_match_central_differences(ac, level):
    x = level.x + np.array([0, 0, 0, 1.0, 0.02, 0.05, 0.1, 0.03, 0.4, 0.1, -0.05, 0.08])
    u = level.u + np.array([0.02, 0.01, -0.03, 4.0])
    A, B = lqr.linearise(ac, x, u)

    def f(xx, uu):
        return np.asarray(dynamics.derivatives(xx, uu, ac))

    def cd(fun, z, eps):
        cols = []
        for i in range(z.size):
            dz = np.zeros_like(z)
            dz[i] = eps[i]
            cols.append((fun(z + dz) - fun(z - dz)) / (2 * eps[i]))
        return np.stack(cols, axis=1)

    ex = 1e-6 * np.maximum(1.0, np.abs(x))
    eu = 1e-6 * np.maximum(1.0, np.abs(u))
    A_fd = cd(lambda z: f(z, u), x, ex)
    B_fd = cd(lambda z: f(x, z), u, eu)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-7 * np.abs(B).max())
    assert np.all(A[:, XN] == 0.0)  # nothing depends on x_N: dropping it is exact


@pytest.mark.parametrize("scale", [None, np.array([1.0, 1.0, 1.0, 100.0])])
def test_gain_equals_python_control(lin, scale):
    A, B = lin
    K = lqr.lqr_gain(A, B, 10.0, input_scale=scale)
    Ar, Br = lqr.reduce(A, B)
    Q, R = lqr.lqr_weights(10.0, input_scale=scale)
    K_ref, _, _ = control.lqr(Ar, Br, Q, R)
    assert K.shape == (4, 11)
    np.testing.assert_allclose(K, np.asarray(K_ref), rtol=1e-7, atol=1e-9 * np.abs(K).max())


def test_closed_loop_stable_and_full_gain(ac, level, lin):
    A, B = lin
    K, _, _ = lqr.design(ac, level.x, level.u, 10.0)
    ev = lqr.closed_loop_eigenvalues(A, B, K)
    assert ev.shape == (11,)
    assert np.all(ev.real < 0.0)
    K12 = lqr.full_gain(K)
    assert K12.shape == (4, 12) and np.all(K12[:, XN] == 0.0)
    np.testing.assert_allclose(lqr.closed_loop_eigenvalues(A, B, K12), ev)
    # the same eigenvalues from python-control's own closed loop
    Ar, Br = lqr.reduce(A, B)
    _, _, E = control.lqr(Ar, Br, *lqr.lqr_weights(10.0, input_scale=lqr.design_input_scale(ac)))
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(np.asarray(E)), rtol=1e-6)


# Table C1 (paper), rows delta_a, delta_e, delta_r, F_T; columns FEEDBACK_STATES
TABLE_C1 = np.array(
    [
        [-0.0003, 0, 0.0007, -0.0052, 0, 5.9738, 0.2191, 0.5757, 6.6334, 0.2436, 0.1324],
        [0.3117, -0.0360, -2.1909, 5.1431, 0.4067, 0.0025, 0.0003, -0.0016, 0.0056, 0, 0],
        [-0.0001, 0.0001, -0.0005, -0.0030, 0, 5.6482, 0.2280, 0.1291, 6.2553, 0.0271, 0.2713],
        [
            13.7652,
            79.1967,
            -106.4399,
            54.3512,
            -2.4391,
            -0.7129,
            -0.252,
            -0.035,
            -0.5947,
            -0.0016,
            0.0067,
        ],
    ]
)


def test_sign_structure_vs_table_c1(ac, level):
    """Surfaces: same signs as Table C1 once the paper's elevator and rudder are taken
    positive the other way (B&M: +delta_e nose down, +delta_r nose left). Thrust: h, V_T, q."""
    assert FEEDBACK_STATES[:5] == ("h", "V_T", "alpha", "theta", "q")
    K, _, _ = lqr.design(ac, level.x, level.u, 10.0)
    flip = np.array([1.0, -1.0, -1.0, 1.0])[:, None]
    ours = K * flip
    lon, lat = slice(0, 5), slice(5, 11)
    for row, cols in ((0, lat), (1, lon), (2, lat)):
        big = np.abs(TABLE_C1[row, cols]) > 0.01
        assert np.array_equal(np.sign(ours[row, cols][big]), np.sign(TABLE_C1[row, cols][big]))
    # thrust: h, V_T and q agree in sign; alpha and theta have the opposite sign (see notes)
    np.testing.assert_array_equal(np.sign(ours[3, [0, 1, 4]]), np.sign(TABLE_C1[3, [0, 1, 4]]))
    np.testing.assert_array_equal(np.sign(ours[3, [2, 3]]), -np.sign(TABLE_C1[3, [2, 3]]))
    # the decoupling: symmetric aircraft -> no surface/lateral cross terms
    assert np.max(np.abs(K[1, lat])) < 1e-9 and np.max(np.abs(K[3, lat])) < 1e-9
    assert np.max(np.abs(K[0, lon])) < 1e-9 and np.max(np.abs(K[2, lon])) < 1e-9
    # magnitudes of the elevator h and q gains and the aileron beta/psi gains are close
    np.testing.assert_allclose(np.abs(K[1, [0, 4]]), np.abs(TABLE_C1[1, [0, 4]]), rtol=0.05)
    np.testing.assert_allclose(np.abs(K[0, [5, 8]]), np.abs(TABLE_C1[0, [5, 8]]), rtol=0.15)
