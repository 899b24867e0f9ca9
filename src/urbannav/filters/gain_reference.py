"""Appendix B's gain check in four forms, with an EKF run beside the ENKF as a second reference.

The paper's Fig. B1 plots "the Frobenius norm of the difference between the closed-form Kalman
gain matrix and its approximation" (Eqs. B1-B2). The raw norm mixes units (metres, radians,
m/s; a gain element has the unit of a state over that of a measurement), and "closed-form" needs
a covariance. At each analysis of sensor ``s`` (the ensemble before it, gain ``K_N (n, m)`` the
analysis applied, on the augmented state of ``n = nx (1 + slots)`` rows), with

    K_ref(P) = P H_aᵀ (H_a P H_aᵀ + R)⁻¹                 (Eq. 10's K_k)

and ``R = diag(σ_z²)`` the filter's measurement noise of the sensor, this reports

    raw          ‖K_ref(P_N) − K_N‖_F,  ‖K_ref(P_N)‖_F            (rows: all, as before)
    normalised   ‖S_x⁻¹ (K_ref(P_N) − K_N) S_z‖_F,  ‖S_x⁻¹ K_ref(P_N) S_z‖_F
    vs EKF P     ‖K_ref(P_EKF) − K_N‖_F,  ‖K_ref(P_EKF)‖_F
    vs EKF P, normalised   the normalised pair with P_EKF

``P_N`` is the forecast ensemble's own sample covariance (Eq. 16, clones included), ``P_EKF``
the prior covariance of an EKF (Eqs. 8-11) that runs beside the ENKF on the same measurements
from the same initial covariance (its own mean, drawn from ``N(x0, P0)`` like any EKF's; it does
not feed the ENKF). ``S_x = diag(σ_x)`` with ``σ_x,i = sqrt(P_ii)`` of the reference ``P`` of the
form, ``S_z = diag(σ_z)``: the scaled gain ``S_x⁻¹ K S_z`` is the move of each state, in its own
prior sigmas, per one-sigma innovation, so the normalised error is dimensionless and does not
change when a state or a measurement changes its unit. The normalised and vs-EKF forms use the
rows of the current state and of the occupied clone slots only (a free slot holds stale members
in the ENKF and zeros in the EKF) and leave out rows with ``σ_x = 0``. ``H_a`` is the model's
selection (or its Jacobian at the ensemble mean, as the raw check). The sensors fused in one
step are stacked by the engine (``sqrt(Σ_s ‖·‖²)`` of each numerator and denominator); the
normalised error of a step is the ratio of the stacked numerator to the stacked denominator
(``sim.gain_study``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from urbannav.filters import enkf, linalg
from urbannav.filters.interface import Estimator

#: The forms, in the order of the vectors :func:`with_ekf_reference`'s ``gain_check`` returns.
FORMS = ("raw", "normalised", "vs EKF P", "vs EKF P, normalised")

#: Domain of the EKF's initial draw: ``fold_in(init key, EKF_INIT_DOMAIN)`` (the ENKF keeps the
#: key it had without the reference, so its members and the raw error are unchanged).
EKF_INIT_DOMAIN = 0x0E4F


class PairState(NamedTuple):
    """The ENKF's state and the reference EKF's."""

    ens: Any
    ekf: Any


def _rows(state: enkf.EnKFState) -> jnp.ndarray:
    """``(n,)`` mask of the rows that carry information: the current block and occupied clones."""
    nx = enkf.block_size(state)
    occ = jnp.concatenate([jnp.ones((1,), bool), state.occupied.astype(bool)])
    return jnp.repeat(occ, nx)


def scaled_pair(K_ref, K, P_ref, sigma_z, rows=None):
    """``(‖S_x⁻¹ (K_ref − K) S_z‖_F, ‖S_x⁻¹ K_ref S_z‖_F)`` with ``σ_x = sqrt(diag(P_ref))``
    (rows with ``σ_x = 0`` or outside ``rows`` left out). ``K_ref, K (n, m)``, ``P_ref (n, n)``,
    ``sigma_z (m,)``."""
    sx = jnp.sqrt(jnp.clip(jnp.diag(P_ref), 0))
    keep = sx > 0 if rows is None else jnp.logical_and(rows, sx > 0)
    w = jnp.where(keep, 1.0 / jnp.where(keep, sx, 1.0), 0.0)[:, None]
    sz = jnp.asarray(sigma_z, K.dtype)[None, :]
    D = w * (K_ref - K) * sz
    B = w * K_ref * sz
    return jnp.sqrt(jnp.sum(D**2)), jnp.sqrt(jnp.sum(B**2))


def normalised_gain_error(K_ref, K, P_ref, sigma_z) -> jnp.ndarray:
    """``‖diag(1/σ_x) (K − K_ref) diag(σ_z)‖_F / ‖diag(1/σ_x) K_ref diag(σ_z)‖_F``,
    ``σ_x = sqrt(diag(P_ref))``: the gain error in units of the states' and measurements'
    sigmas, relative (dimensionless; invariant to the units of states and measurements)."""
    e, n = scaled_pair(K_ref, K, P_ref, sigma_z)
    return e / n


class EnsembleWithEKF(Estimator):
    """An ensemble estimator ``ens`` with an EKF ``ekf`` beside it (state :class:`PairState`):
    the mean, covariance and every update are the ensemble's (the EKF only follows), and
    ``gain_check`` returns the vectors ``(errors (4,), norms (4,))`` of :data:`FORMS`.
    ``ekf_step_fn(x, u)``: the EKF's one-state process step (default the one ``predict`` is
    given)."""

    def __init__(self, ens: Estimator, ekf: Estimator, ekf_step_fn=None):
        self.ens, self.ekf, self.ekf_step_fn = ens, ekf, ekf_step_fn
        self.kind = ens.kind
        self.ensemble_step = ens.ensemble_step
        self.members = ens.members

    def init(self, key, x0, P0, n_slots=0):
        return PairState(
            self.ens.init(key, x0, P0, n_slots),
            self.ekf.init(jax.random.fold_in(key, EKF_INIT_DOMAIN), x0, P0, n_slots),
        )

    def predict(self, state, u, step_fn, Q, key=None):
        return PairState(
            self.ens.predict(state.ens, u, step_fn, Q, key),
            self.ekf.predict(state.ekf, u, self.ekf_step_fn or step_fn, Q, None),
        )

    def update(self, state, model, z, sigma, valid=True, slot=None, key=None, aux=None):
        e, info = self.ens.update(state.ens, model, z, sigma, valid, slot, key, aux)
        k, _ = self.ekf.update(state.ekf, model, z, sigma, valid, slot, None, aux)
        return PairState(e, k), info

    def gain_check(self, state_before, model, sigma, slot, info, aux=None):
        e = state_before.ens
        H = None
        idx = model.idx
        if not model.linear:
            nx = enkf.block_size(e)
            xm = jnp.mean(e.X, axis=1)
            xb = lax.dynamic_slice(
                xm, (jnp.asarray(linalg.block_start(nx, slot), jnp.int32),), (nx,)
            )
            H, idx = model.jacobian(xb, aux)[1], None
        P_n = enkf.full_mean_cov(e)[1]
        P_k = state_before.ekf.P
        Kn = enkf.closed_form_gain(e, idx, sigma=sigma, slot=slot, H=H, P=P_n)
        Kk = enkf.closed_form_gain(e, idx, sigma=sigma, slot=slot, H=H, P=P_k)
        rows = _rows(e)
        r = rows[:, None]
        raw = (jnp.sqrt(jnp.sum((Kn - info.K) ** 2)), jnp.sqrt(jnp.sum(Kn**2)))
        nrm = scaled_pair(Kn, info.K, P_n, sigma, rows)
        vs = (
            jnp.sqrt(jnp.sum(jnp.where(r, Kk - info.K, 0) ** 2)),
            jnp.sqrt(jnp.sum(jnp.where(r, Kk, 0) ** 2)),
        )
        vsn = scaled_pair(Kk, info.K, P_k, sigma, rows)
        forms = (raw, nrm, vs, vsn)
        return jnp.stack([f[0] for f in forms]), jnp.stack([f[1] for f in forms])

    def clone(self, state, slot):
        return PairState(self.ens.clone(state.ens, slot), self.ekf.clone(state.ekf, slot))

    def release(self, state, slot):
        return PairState(self.ens.release(state.ens, slot), self.ekf.release(state.ekf, slot))

    def occupied(self, state):
        return self.ens.occupied(state.ens)

    def mean_cov(self, state):
        return self.ens.mean_cov(state.ens)

    def mean_std(self, state):
        return self.ens.mean_std(state.ens)


def with_ekf_reference(ens: Estimator, ekf: Estimator, ekf_step_fn=None) -> Estimator:
    """``ens`` (the ENKF) with an EKF beside it (:class:`EnsembleWithEKF`)."""
    return EnsembleWithEKF(ens, ekf, ekf_step_fn)
