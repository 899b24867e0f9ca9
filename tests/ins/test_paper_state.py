"""The paper's 12 states of the INS nominal (``ins/paper_state.py``): the closed-form error-state
Jacobian against forward-mode differentiation of ``paper_state(inject(nominal, dx))`` and
against central differences, at random attitudes, velocities and biases (float64)."""

import jax.numpy as jnp
import numpy as np

from urbannav.ins import error_state as es
from urbannav.ins import mechanisation as me
from urbannav.ins import paper_state as ps


def _states(n=20, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = me.quat_from_euler(*rng.uniform([-1.0, -0.7, -3.0], [1.0, 0.7, 3.0]))
        v = rng.normal(size=3) * 5 + [25.0, 3.0, 1.0]
        nav = me.NavState(jnp.asarray(rng.normal(size=3) * 100), jnp.asarray(v), q)
        st = es.InsState(nav, jnp.zeros(3), jnp.asarray(rng.normal(size=3) * 1e-3))
        wind = jnp.asarray(rng.normal(size=3))
        yield st, jnp.asarray(rng.normal(size=3) * 0.1), float(rng.uniform(-3, 3)), wind


def test_closed_form_jacobian_equals_forward_mode_and_finite_differences():
    worst_ad, worst_fd = 0.0, 0.0
    for st, w, psi_ref, wind in _states():
        for wn in (None, wind):
            x1, J1 = ps.error_jacobian(st, w, psi_ref, wn)
            x2, J2 = ps.error_jacobian_autodiff(st, w, psi_ref, wn)
            # (inject of a zero error renormalises the quaternion: the last bits)
            np.testing.assert_allclose(np.asarray(x1), np.asarray(x2), rtol=1e-13, atol=1e-12)
            worst_ad = max(worst_ad, float(jnp.max(jnp.abs(J1 - J2))))
            h = 1e-6
            fd = np.stack(
                [
                    (ps.paper_state(es.inject(st, h * e), w, psi_ref, wn)
                     - ps.paper_state(es.inject(st, -h * e), w, psi_ref, wn)) / (2 * h)
                    for e in jnp.eye(15)
                ],
                axis=1,
            )  # fmt: skip
            worst_fd = max(worst_fd, float(np.max(np.abs(np.asarray(J1) - fd))))
    assert worst_ad < 1e-12, worst_ad
    assert worst_fd < 1e-6, worst_fd
