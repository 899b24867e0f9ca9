"""The strapdown INS as an estimator: an error-state EKF propagated by the IMU (issue 32, item 3).

``filter.kind = "ins"``. Unlike the model-based filters (EKF, ENKF, UKF: the aircraft's
equations with the commanded inputs, Eqs. 7-9), this estimator knows nothing of the aircraft:
it mechanises the IMU's samples (:mod:`urbannav.ins.mechanisation`, local NED, flat Earth,
gravity 9.81 m/s^2 constant, Earth rate neglected, attitude as a unit quaternion) and
estimates the errors ``dx = [dp, dv, dtheta, db_a, db_g]`` (15,) of that navigation solution
and of the bias estimates (:mod:`urbannav.ins.error_state`: NED attitude error, Gauss-Markov
biases with the IMU's correlation times). Per step (``predict``, with the
:class:`~urbannav.filters.interface.ProcessInput` of the IMU sample that arrives)::

    nominal_{k+1} = mechanise(nominal_k, f_meas - b_a, w_meas - b_g, T)    (trapezoid)
    b_{k+1}       = exp(-T / tau) b_k
    P_cc         <- Phi P_cc Phi^T + Qd,    P_cs <- Phi P_cs                (clones held)

with ``(Phi, Qd)`` over the sampling period ``T`` by Van Loan or to first order (option
``ins_discretisation``). At the first sample the bias blocks of ``P`` are set from the IMU's
stated turn-on and in-run sigmas (the bias estimates start at zero).

Measurements (``update``) are every sensor's own, in the paper's state: the nominal is mapped
to ``x = [x_N, x_E, h, V_T, alpha, beta, phi, theta, psi, p, q, r]`` by
:func:`urbannav.ins.paper_state.paper_state` (still air: the INS's ground velocity is taken as
the air-relative one; rates = the latest gyro sample minus its bias estimate), and the
measurement's Jacobian with respect to the error state is ``H = H_x J`` with ``H_x`` the
measurement model's own (:meth:`urbannav.measurement.MeasModel.jacobian`, the EKF's) and ``J =
dx/d dx`` (:func:`urbannav.ins.paper_state.error_jacobian`), so GPS, GNSS loose and tight,
LTE, range, air data, vision, baro and magnetometer are fused unchanged. Update (Joseph form)
on the augmented error ``[dx_c, dx_s0, ...]``::

    nu = z - h(x_b),  S = H P H^T + R,  K = P H^T S^-1,  dx = K nu,
    P+ = (I - K H) P (I - K H)^T + K R K^T,  nis = nu^T S^-1 nu

(for a diagonal ``R``, the engine's sensors, as sequential scalar rows:
:func:`urbannav.ins.filter.sequential_update`, equal in exact arithmetic), then every block's estimate is injected into its nominal (current and clones) and the error
reset (``P <- G_r P G_r^T``, ``G_r`` block-diagonal of :func:`~urbannav.ins.error_state.
reset_jacobian`). Delayed measurements are fused against a clone of the nominal and its error
taken at their acquisition (stochastic cloning, Sec. III.E, as the other estimators): a clone
slot holds a nominal state, its gyro sample and heading reference, and a 15-row block of
``P``.

The engine sees the paper's mean and covariance (``mean_cov``): ``x`` as above and ``P_x = J
P_cc J^T`` plus, on ``p, q, r``, the variance of one gyro sample about the bias-corrected rate
(white noise ``N^2 / T`` and the unestimated scale factor and misalignment on the measured
rate), so the controller flies on the INS as an autopilot does and the NEES is over the
estimated states.

State :class:`InsEstimatorState`; shapes static: ``P (15 (1 + S), 15 (1 + S))`` with ``S`` the
clone slots.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from urbannav.filters.interface import Estimator, ProcessInput, UpdateInfo
from urbannav.filters.linalg import cov_sqrt
from urbannav.ins import error_state as es
from urbannav.ins import filter as insf
from urbannav.ins import mechanisation as me
from urbannav.ins import paper_state as ps
from urbannav.ins.imu_errors import ImuParams

NE = es.N_ERROR


class InsEstimatorState(NamedTuple):
    """``core``: the :class:`~urbannav.ins.filter.InsFilterState` of the current block (the
    nominal at the latest sample, the augmented error covariance ``P``, the latest IMU sample,
    whether one has been seen); ``clones``: the slots' nominal states (leaves with a leading
    ``S`` axis); ``clone_w (S, 3)``, ``clone_psi (S,)``: their gyro samples and heading
    references; ``occupied (S,)``; ``psi_ref ()``: the continued heading of the current block;
    ``rate_var (3,)``: the variance of the rate estimates about the truth (``mean_cov``)."""

    core: insf.InsFilterState
    clones: es.InsState
    clone_w: Any
    clone_psi: Any
    occupied: Any
    psi_ref: Any
    rate_var: Any


class Options(BaseModel):
    """``[filter]`` keys of the INS."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    ins_discretisation: Literal["van-loan", "first-order"] = Field(
        "first-order",
        description="ins: (Phi, Qd) of the error model over an IMU period: Van Loan's exact "
        "pair or I + F T, G Qc G^T T",
    )


def _rate_var(p: ImuParams, w_meas, period_s):
    """Variance ``(3,)`` of ``w_meas - b_g`` about the true rate that the bias estimate does not
    cover: white noise ``N^2 / T`` and the scale factor and misalignment on ``w_meas``."""
    g = p.gyro
    w2 = w_meas * w_meas
    return (
        g.noise_density**2 / period_s
        + g.scale_sigma**2 * w2
        + g.misalign_sigma_rad**2 * (jnp.sum(w2) - w2)
    )


def _gravity_term(p: ImuParams, f_meas):
    """``(3,)`` the variance that the accelerometers' scale factor and misalignment add to
    their bias at the first sample, as they act on the specific force then (near level flight
    mostly gravity: the scale factor of the vertical axis and the misalignment of the
    horizontal ones times ``g``): ``var_i = s_i^2 f_i^2 + m_i^2 sum_{j != i} f_j^2``. The 15-state
    error model has no scale or misalignment states; held constant, these errors act as turn-on
    biases, which the bias states then absorb (a first-order treatment: in manoeuvres the
    specific force changes and the absorbed part with it)."""
    a = p.accel
    f2 = f_meas * f_meas
    return a.scale_sigma**2 * f2 + a.misalign_sigma_rad**2 * (jnp.sum(f2) - f2)


def _inject_all(state: InsEstimatorState, dx, P):
    """Inject the augmented estimate ``dx`` into the current and every clone's nominal; the
    reset of ``P`` (block-diagonal ``G_r``; :func:`urbannav.ins.error_state.inject_and_reset`
    per block)."""
    n_slots = state.occupied.shape[0]
    blocks = dx.reshape(1 + n_slots, NE)
    nominal = es.inject(state.core.nominal, blocks[0])
    clones = state.clones
    if n_slots:
        clones = jax.vmap(es.inject)(state.clones, blocks[1:])
    # G_r P G_r^T, G_r = I but the attitude blocks g_b = I + [dtheta_b / 2 x]: the attitude
    # rows, then columns, of all blocks at once (static indices; one gather and scatter each)
    att = np.asarray([NE * b + 6 + i for b in range(1 + n_slots) for i in range(3)])
    g = jnp.eye(3, dtype=P.dtype) + 0.5 * jax.vmap(es.skew)(blocks[:, 6:9])  # (1 + S, 3, 3)
    rows = jnp.einsum("bij,bjn->bin", g, P[att, :].reshape(1 + n_slots, 3, -1))
    P = P.at[att, :].set(rows.reshape(att.size, -1))
    cols = jnp.einsum("bij,njb->nib", g, P[:, att].reshape(-1, 1 + n_slots, 3).transpose(0, 2, 1))
    P = P.at[:, att].set(cols.transpose(0, 2, 1).reshape(-1, att.size))
    core = state.core._replace(nominal=nominal, P=0.5 * (P + P.T))
    return state._replace(core=core, clones=clones)


class INS(Estimator):
    """The error-state INS (module docstring) through the estimator interface."""

    kind = "ins"
    process_input = True
    #: the bias estimates, accelerometers (m/s^2) then gyros (rad/s)
    aux_state_names = tuple(f"b_{s}_{a}" for s in ("a", "g") for a in ("x", "y", "z"))

    def __init__(self, *, draw_initial: bool = True, exact: bool = False):
        self.draw_initial = bool(draw_initial)
        self.exact = bool(exact)

    # ---- prior ---------------------------------------------------------------------------

    def init(self, key, x0, P0, n_slots: int = 0) -> InsEstimatorState:
        """The nominal at the paper's ``x0 (12,)`` (still air), the error's position, velocity
        and attitude covariance mapped from ``P0 (12, 12)`` (Table 8;
        :func:`~urbannav.ins.paper_state.error_covariance`), drawn from it as the paper draws
        its filters' priors; biases zero (their covariance is set at the first sample)."""
        x0 = jnp.asarray(x0)
        dtype = x0.dtype
        if x0.shape[0] != 12:
            raise ValueError("the INS estimates the paper's 12 states (no wind states)")
        nav = ps.nominal_from_paper(x0, dtype)
        z3 = jnp.zeros(3, dtype)
        nominal = es.InsState(nav, z3, z3)
        w0, psi0 = x0[9:12], x0[8]
        P9 = ps.error_covariance(nominal, jnp.asarray(P0, dtype), w0, psi0)
        if self.draw_initial:
            d9 = cov_sqrt(P9) @ jax.random.normal(key, (9,), dtype)
            nominal = es.inject(nominal, jnp.concatenate([d9, jnp.zeros(6, dtype)]))
        n = NE * (1 + n_slots)
        P = jnp.zeros((n, n), dtype).at[:9, :9].set(P9)
        core = insf.InsFilterState(nominal, P, z3, w0, jnp.asarray(False))
        clones = jax.tree.map(lambda a: jnp.broadcast_to(a, (n_slots, *a.shape)), nominal)
        return InsEstimatorState(
            core,
            clones,
            jnp.zeros((n_slots, 3), dtype),
            jnp.zeros((n_slots,), dtype),
            jnp.zeros((n_slots,), bool),
            psi0,
            jnp.diag(jnp.asarray(P0, dtype))[9:12],
        )

    # ---- propagation by the IMU ----------------------------------------------------------

    def predict(self, state, u, step_fn=None, Q=None, key=None, inputs: ProcessInput = None):
        """Mechanise the IMU sample of ``inputs`` over its period
        (:func:`urbannav.ins.filter.predict`, clone blocks held); hold when no sample
        arrives. ``u``, ``step_fn``, ``Q``, ``key`` are not used (no aircraft model)."""
        if inputs is None:
            raise ValueError("the INS is propagated by an IMU: predict needs its ProcessInput")
        p: ImuParams = inputs.params
        core = state.core
        dtype = core.P.dtype
        dt = jnp.asarray(inputs.period_s, dtype)
        z = jnp.asarray(inputs.z, dtype)
        # the first sample: the bias estimates' covariance from the IMU's stated sigmas
        b_var = jnp.concatenate(
            [p.accel.turn_on_sigma**2 + p.accel.gm_sigma**2 + _gravity_term(p, z[:3]),
             p.gyro.turn_on_sigma**2 + p.gyro.gm_sigma**2]
        )  # fmt: skip
        # (only the 6 x 6 block differs: select it, not the whole augmented covariance)
        blk = jnp.where(core.primed, core.P[9:15, 9:15], jnp.diag(b_var).astype(dtype))
        core = core._replace(P=core.P.at[9:15, 9:15].set(blk))
        core = insf.predict(core, z[:3], z[3:6], p, dt, self.exact)
        psi_q = me.quat_to_euler(core.nominal.nav.q_nb)[2]
        new = state._replace(
            core=core,
            psi_ref=state.psi_ref + ps.wrap_pi(psi_q - state.psi_ref),
            rate_var=_rate_var(p, z[3:6], dt).astype(dtype),
        )
        valid = jnp.asarray(inputs.valid)
        return jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, state)

    # ---- fusion --------------------------------------------------------------------------

    def _block_nominal(self, state: InsEstimatorState, slot):
        if slot is None:
            return state.core.nominal, state.core.w_prev_b, state.psi_ref, 0
        nom = jax.tree.map(lambda a: a[slot], state.clones)
        return nom, state.clone_w[slot], state.clone_psi[slot], NE * (1 + slot)

    def update(self, state, model, z, sigma, valid=True, slot=None, key=None, aux=None):
        """Fuse ``z = h(x_b) + v`` (module docstring) on the current block or clone ``slot``:
        :func:`urbannav.ins.filter.kalman_update` on the augmented error, then every block
        injected and reset."""
        P = state.core.P
        dtype = P.dtype
        nom, w, psi, col0 = self._block_nominal(state, slot)
        x_b, J = ps.error_jacobian(nom, w, psi)
        hx, Hx = model.jacobian(x_b, aux)
        hx = hx.astype(dtype)
        m, n = hx.shape[0], P.shape[0]
        H = jax.lax.dynamic_update_slice(
            jnp.zeros((m, n), dtype),
            (Hx @ J).astype(dtype),
            (jnp.int32(0), jnp.asarray(col0, jnp.int32)),
        )
        nu = jnp.asarray(z, dtype) - hx
        sig = jnp.asarray(sigma, dtype)
        if sig.ndim == 2:  # static: a full R (a correlated fix): the batch form
            dx, P_plus, nis = insf.kalman_update(P, nu, H, sig)
        else:  # R = diag(sigma^2): scalar rows (the engine's sensors)
            r = jnp.broadcast_to(sig, (m,)) ** 2
            dx, P_plus, nis = insf.sequential_update(P, nu, H, r)
        new = _inject_all(state, dx, P_plus)
        valid = jnp.asarray(valid, bool)
        out = jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, state)
        nan = jnp.asarray(jnp.nan, dtype)
        return out, UpdateInfo(jnp.where(valid, nu, nan), jnp.where(valid, nis, nan))

    # ---- clones --------------------------------------------------------------------------

    def clone(self, state: InsEstimatorState, slot) -> InsEstimatorState:
        """The current nominal, gyro sample, heading and error block into ``slot``; the
        slot's rows and columns of ``P`` those of the current block."""
        core = state.core
        s0 = jnp.asarray(NE * (1 + slot), jnp.int32)
        zero = jnp.int32(0)
        P = jax.lax.dynamic_update_slice(core.P, core.P[:NE, :], (s0, zero))
        P = jax.lax.dynamic_update_slice(P, P[:, :NE], (zero, s0))
        clones = jax.tree.map(lambda c, a: c.at[slot].set(a), state.clones, core.nominal)
        return state._replace(
            core=core._replace(P=P),
            clones=clones,
            clone_w=state.clone_w.at[slot].set(core.w_prev_b),
            clone_psi=state.clone_psi.at[slot].set(state.psi_ref),
            occupied=state.occupied.at[slot].set(True),
        )

    def release(self, state: InsEstimatorState, slot) -> InsEstimatorState:
        """Marginalise ``slot``: zero its rows and columns of ``P`` (its nominal is kept: a
        valid state that carries no information)."""
        P = state.core.P
        keep = jax.lax.dynamic_update_slice(
            jnp.ones((P.shape[0],), P.dtype),
            jnp.zeros((NE,), P.dtype),
            (jnp.asarray(NE * (1 + slot), jnp.int32),),
        )
        return state._replace(
            core=state.core._replace(P=P * keep[:, None] * keep[None, :]),
            occupied=state.occupied.at[slot].set(False),
        )

    # ---- moments in the paper's state ----------------------------------------------------

    def mean_cov(self, state: InsEstimatorState):
        """The paper's ``x (12,)`` and ``P_x (12, 12)`` (module docstring)."""
        core = state.core
        x, J = ps.error_jacobian(core.nominal, core.w_prev_b, state.psi_ref)
        P = J @ core.P[:NE, :NE] @ J.T
        P = P.at[9:12, 9:12].add(jnp.diag(state.rate_var))
        return x, 0.5 * (P + P.T)

    def aux_mean_std(self, state: InsEstimatorState):
        """The bias estimates ``[b_a, b_g] (6,)`` and their 1-sigma (6,)."""
        nom = state.core.nominal
        return jnp.concatenate([nom.b_a, nom.b_g]), jnp.sqrt(
            jnp.clip(jnp.diag(state.core.P)[9:15], 0)
        )


def build(options: Options | None = None, *, draw_initial: bool = True) -> INS:
    """The INS as an :class:`~urbannav.filters.interface.Estimator` (``draw_initial``: the
    prior drawn from ``N(x0, P0)`` as the paper does; False starts at ``x0``)."""
    opts = options or Options()
    return INS(draw_initial=draw_initial, exact=opts.ins_discretisation == "van-loan")
