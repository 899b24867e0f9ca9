"""Per-satellite gating of single-differenced pseudoranges for tight coupling (issue 33 item 2;
JAX, static shapes). GNSS-specific: the generic estimator gate is not here.

Measurement (:mod:`urbannav.gnss.coupling`): ``z_i = rho_i - rho_r`` on the rows ``i`` used
(reference satellite ``r`` excluded), ``R = diag(sigma_i^2) + sigma_r^2 1 1^T`` on those rows
(the common reference noise correlates every difference). Innovation ``nu = z - h(x^-)`` with
``S = H P H^T + R`` (``H`` the Jacobian of the differences at the prior, ``P`` the prior
covariance). Row ``i``'s marginal is ``nu_i ~ N(0, S_ii)`` whatever the correlation, so
``d_i = nu_i^2 / S_ii ~ chi2(1)``: the row is rejected when ``d_i > gamma``, with
``gamma = chi2_{1 - p_fa}(1)`` (false-alarm probability ``p_fa`` per row) or ``gamma = k^2``
for a gate of ``k`` standard deviations (PX4's ``EKF2_GPS_P_GATE`` form; ``p_fa = 2 Phi(-k)``).
A bias ``b`` on satellite ``i != r`` moves only row ``i``: ``d_i ~ ncx2(1, b^2 / S_ii)``. A bias
on the reference moves every row by ``-b``: per-row gating then rejects many rows at once
(``all_rejected``), which points at the reference. The joint NIS ``nu^T S^-1 nu ~ chi2(m)`` over
the ``m`` rows is returned too.

The filters fuse the whitened rows ``L^-1 z`` (``R = L L^T``); whitening mixes the rows (``L``
is lower triangular), so the per-satellite test must be made on the unwhitened differences:
:func:`gate_whitened` maps a whitened innovation ``nu_w`` and its covariance ``S_w`` back with
``nu = L nu_w``, ``S = L S_w L^T``. Rejected satellites are then dropped from ``received`` and
the measurement rebuilt (``coupling.tight_measurement``: the reference, the highest received
satellite, stays the same as long as it is not itself rejected).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.receiver import reduced_range


def gate_threshold(*, gate_sigma: float | None = None, p_fa: float | None = None) -> float:
    """``gamma`` on ``d_i = nu_i^2 / S_ii`` (set-up): ``gate_sigma^2`` or
    ``chi2_{1 - p_fa}(1)``; exactly one of the two."""
    from scipy import stats

    if (gate_sigma is None) == (p_fa is None):
        raise InputError("give exactly one of gate_sigma and gate_probability",
                         field="gate_sigma")  # fmt: skip
    if gate_sigma is not None:
        k = gate_sigma
        if not (isinstance(k, int | float | np.number) and np.isfinite(k) and k > 0):
            raise InputError("gate_sigma must be > 0", field="gate_sigma", value=gate_sigma)
        return float(k) ** 2
    if not (isinstance(p_fa, int | float | np.number) and np.isfinite(p_fa) and 0 < p_fa < 1):
        raise InputError("gate_probability must be in (0, 1)", field="gate_probability",
                         value=p_fa)  # fmt: skip
    return float(stats.chi2.isf(float(p_fa), 1))


def sd_covariance(sigma_m, rows, ref):
    """``R (ns, ns)``: ``diag(sigma_i^2) + sigma_r^2 1 1^T`` on ``rows``, identity elsewhere
    (as :func:`urbannav.gnss.coupling.tight_measurement`)."""
    s2 = jnp.asarray(sigma_m) ** 2
    m = rows.astype(s2.dtype)
    return jnp.diag(jnp.where(rows, s2, 1.0)) + s2[ref] * jnp.outer(m, m)


class SdGate(NamedTuple):
    """``accept (ns,)``: rows kept (``rows`` and ``d_i <= gamma``); ``rejected (ns,)``;
    ``d (ns,)``: normalised squared innovations (0 off the rows); ``nis ()``: joint NIS over the
    rows; ``dof ()``: their number; ``all_rejected ()``: every row rejected (the reference is
    suspect)."""

    accept: jnp.ndarray
    rejected: jnp.ndarray
    d: jnp.ndarray
    nis: jnp.ndarray
    dof: jnp.ndarray
    all_rejected: jnp.ndarray


def gate_single_differences(nu, S, rows, gamma) -> SdGate:
    """Per-satellite test of the single-difference innovations ``nu (ns,)`` with covariance
    ``S (ns, ns)`` on ``rows (ns,)`` bool against ``gamma`` (module doc; may be traced)."""
    rows = jnp.asarray(rows, bool)
    nu = jnp.where(rows, nu, 0.0)
    sii = jnp.where(rows, jnp.diagonal(S), 1.0)
    d = jnp.where(rows, nu**2 / sii, 0.0)
    rej = rows & (d > gamma)
    m = rows.astype(nu.dtype)
    Sj = S * jnp.outer(m, m) + jnp.diag(1.0 - m)  # unused rows: unit, uncorrelated
    nis = nu @ jnp.linalg.solve(Sj, nu)
    n = jnp.sum(rows)
    return SdGate(rows & ~rej, rej, d, nis, n, (n > 0) & (jnp.sum(rej) == n))


def gate_whitened(nu_w, S_w, L_inv, rows, gamma) -> SdGate:
    """:func:`gate_single_differences` of whitened innovations ``nu_w = L^-1 nu`` with
    covariance ``S_w = L^-1 S L^-T`` (the filters' form), mapped back with ``L = (L^-1)^-1``."""
    L = jnp.linalg.inv(L_inv)
    return gate_single_differences(L @ nu_w, L @ S_w @ L.T, rows, gamma)


def gate_at_prior(sat, rho, sigma_m, received, el_rad, mu, cov, gamma) -> SdGate:
    """:func:`gate_single_differences` of one acquisition's reduced pseudoranges ``rho (ns,)``
    against a prior position ``N(mu (3,), cov (3, 3))``: the reference ``r`` is the highest
    ``received`` satellite (as :func:`urbannav.gnss.coupling.tight_measurement`), ``nu_i =
    (rho_i - rho_r) - (d_i(mu) - d_r(mu))`` with the reduced ranges ``d`` of
    :func:`urbannav.gnss.receiver.reduced_range`, ``S = H cov H^T + R`` with ``H_i = -(e_i -
    e_r)`` (``e`` the unit line-of-sight vectors at ``mu``) and ``R`` of :func:`sd_covariance`.
    The reference itself is never rejected."""
    ns = received.shape[0]
    ref = jnp.argmax(jnp.where(received, el_rad, -jnp.inf))
    rows = received & (jnp.arange(ns) != ref)
    d = reduced_range(sat, mu)
    nu = (rho - rho[ref]) - (d - d[ref])
    los = sat - mu[None, :]
    e = los / jnp.linalg.norm(los, axis=-1, keepdims=True)
    H = -(e - e[ref][None, :])
    S = H @ cov @ H.T + sd_covariance(sigma_m, rows, ref)
    return gate_single_differences(nu, S, rows, gamma)
