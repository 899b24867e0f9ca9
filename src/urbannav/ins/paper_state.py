"""The paper's 12 states (Eq. 1) from the strapdown INS's nominal state, and back (issue 32).

The engine, the controller (Eq. 3), the records and the measurement models speak the paper's
state ``x = [x_N, x_E, h, V_T, alpha, beta, phi, theta, psi, p, q, r]`` (:mod:`urbannav.states`).
The INS carries ``(p_n, v_n, q_nb, b_a, b_g)`` (:mod:`urbannav.ins.error_state`) and the latest
raw gyro sample. :func:`paper_state` maps one to the other::

    x_N, x_E, h      = p_n[0], p_n[1], -p_n[2]
    v_b              = C_nb^T (v_n - w_n)                  air-relative body velocity
    V_T, alpha, beta = |v_b|, atan2(v_b[2], v_b[0]), asin(v_b[1] / |v_b|)
    phi, theta, psi  = the 3-2-1 Euler angles of q_nb, psi continued from ``psi_ref``
    p, q, r          = w_meas - b_g                        bias-corrected body rates

``w_n`` is the wind the INS assumes (zero unless the caller has an estimate: in wind the INS's
``V_T, alpha, beta`` are then ground-relative, docs/ins.md). The heading is continued from a
reference ``psi_ref`` (``psi = psi_ref + wrap(psi_q - psi_ref)``) so that it follows the
truth's unwrapped heading through turns (the paper's ``psi`` is not wrapped; innovations and the
controller subtract it as a number).

:func:`error_jacobian` is ``d x / d dx`` (12, 15) at ``dx = 0`` about the nominal in closed
form (:func:`error_jacobian_autodiff`: by forward-mode differentiation of
``paper_state(inject(nominal, dx))``, the tests' reference): the error-state Jacobian of any measurement ``h(x)`` of the paper's state is
``H_x @ error_jacobian``. :func:`error_covariance` maps the paper's initial covariance
(Table 8) to the error state's position, velocity and attitude blocks by the inverse of the
square (9, 9) block of that Jacobian (exact to first order). Pure JAX, static shapes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from urbannav.ins import error_state as es
from urbannav.ins.mechanisation import NavState, quat_from_euler, quat_to_dcm, quat_to_euler


def wrap_pi(a):
    """``a`` wrapped to ``(-pi, pi]``."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)


def paper_state(state: es.InsState, w_meas_b, psi_ref, wind_n=None):
    """The paper's ``x (12,)`` of the nominal ``state`` with the raw gyro sample ``w_meas_b``
    (3,) and the heading reference ``psi_ref`` () (module docstring)."""
    nav = state.nav
    c = quat_to_dcm(nav.q_nb)
    v_n = nav.v_n if wind_n is None else nav.v_n - wind_n
    v_b = c.T @ v_n
    speed = jnp.sqrt(jnp.sum(v_b * v_b))
    safe = jnp.where(speed > 0, speed, 1.0)
    alpha = jnp.arctan2(v_b[2], v_b[0])
    beta = jnp.arcsin(jnp.clip(v_b[1] / safe, -1.0, 1.0))
    e = quat_to_euler(nav.q_nb)
    psi = psi_ref + wrap_pi(e[2] - psi_ref)
    rates = w_meas_b - state.b_g
    return jnp.concatenate(
        [
            jnp.stack([nav.p_n[0], nav.p_n[1], -nav.p_n[2], speed, alpha, beta, e[0], e[1], psi]),
            rates,
        ]
    )


def error_jacobian(state: es.InsState, w_meas_b, psi_ref, wind_n=None):
    """``(x (12,), J (12, 15))``: :func:`paper_state` and its derivative with respect to the
    error state at ``dx = 0``, in closed form (first order in ``dx``; the tests check it against
    forward-mode and finite differences of ``paper_state(inject(nominal, dx))``)::

        d(x_N, x_E, h) / d dp = diag(1, 1, -1)
        v_b = C^T (v_n - w_n)  ->  d v_b = C^T d dv + C^T [(v_n - w_n) x] d dtheta
        d(V_T, alpha, beta) / d v_b = D = [ v_b^T / V ;
                                            (-w, 0, u) / (u^2 + w^2) ;
                                            (e_y^T - v v_b^T / V^2) / sqrt(V^2 - v^2) ]
        d(phi, theta, psi) / d dtheta = E^-1,  E = [C_z(psi) C_y(theta) e_x, C_z(psi) e_y, e_z]
        d(p, q, r) / d db_g = -I

    with ``v_b = (u, v, w)`` and ``E`` the map from Euler-angle rates to the NED angular
    velocity (3-2-1 angles)."""
    x = paper_state(state, w_meas_b, psi_ref, wind_n)
    nav = state.nav
    dtype = nav.p_n.dtype
    c = quat_to_dcm(nav.q_nb)
    v_n = nav.v_n if wind_n is None else nav.v_n - wind_n
    v_b = c.T @ v_n
    u, v, w = v_b[0], v_b[1], v_b[2]
    V2 = jnp.sum(v_b * v_b)
    V = jnp.sqrt(V2)
    uw2 = u * u + w * w
    one = jnp.ones((), dtype)
    zero = jnp.zeros((), dtype)
    D = jnp.stack(
        [
            v_b / V,
            jnp.stack([-w, zero, u]) / uw2,
            (jnp.stack([zero, one, zero]) - v * v_b / V2) / jnp.sqrt(uw2),
        ]
    )
    dvb_dv = c.T
    dvb_dth = c.T @ es.skew(v_n)
    phi, theta, psi = x[6], x[7], x[8]
    cp, sp = jnp.cos(psi), jnp.sin(psi)
    ct, tt = jnp.cos(theta), jnp.tan(theta)
    del phi
    e_inv = jnp.stack(
        [
            jnp.stack([cp / ct, sp / ct, zero]),
            jnp.stack([-sp, cp, zero]),
            jnp.stack([tt * cp, tt * sp, one]),
        ]
    )
    J = jnp.zeros((12, es.N_ERROR), dtype)
    J = J.at[0:3, 0:3].set(jnp.diag(jnp.stack([one, one, -one])))
    J = J.at[3:6, 3:6].set(D @ dvb_dv)
    J = J.at[3:6, 6:9].set(D @ dvb_dth)
    J = J.at[6:9, 6:9].set(e_inv)
    J = J.at[9:12, 12:15].set(-jnp.eye(3, dtype=dtype))
    return x, J


def error_jacobian_autodiff(state: es.InsState, w_meas_b, psi_ref, wind_n=None):
    """:func:`error_jacobian` by forward-mode differentiation of ``paper_state(inject(state,
    dx))`` (the reference the tests compare the closed form with)."""
    dtype = state.nav.p_n.dtype

    def f(dx):
        y = paper_state(es.inject(state, dx), w_meas_b, psi_ref, wind_n)
        return y, y

    J, x = jax.jacfwd(f, has_aux=True)(jnp.zeros(es.N_ERROR, dtype))
    return x, J


def nominal_from_paper(x, dtype=None) -> NavState:
    """The navigation state ``(p_n, v_n, q_nb)`` of a paper state ``x (12,)`` in still air:
    ``v_n = C_nb v_b(V_T, alpha, beta)``."""
    x = jnp.asarray(x, dtype)
    V, a, b = x[3], x[4], x[5]
    v_b = jnp.stack([V * jnp.cos(a) * jnp.cos(b), V * jnp.sin(b), V * jnp.sin(a) * jnp.cos(b)])
    q = quat_from_euler(x[6], x[7], x[8])
    p_n = jnp.stack([x[0], x[1], -x[2]])
    return NavState(p_n, quat_to_dcm(q) @ v_b, q)


def error_covariance(state: es.InsState, P0_paper, w_meas_b, psi_ref):
    """The (9, 9) covariance of ``[dp, dv, dtheta]`` whose image under the Jacobian of
    :func:`paper_state` is the paper covariance's position, speed/angle-of-attack/sideslip and
    attitude block (rows 0-8 of ``P0_paper (12, 12)``): ``J9^-1 P0[:9, :9] J9^-T``."""
    _, J = error_jacobian(state, w_meas_b, psi_ref)
    J9 = J[:9, :9]
    Pin = jnp.linalg.solve(J9, jnp.asarray(P0_paper)[:9, :9])
    out = jnp.linalg.solve(J9, Pin.T).T
    return 0.5 * (out + out.T)
