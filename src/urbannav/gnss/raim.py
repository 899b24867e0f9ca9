"""Receiver autonomous integrity monitoring with fault detection and exclusion (RAIM FDE) on
the weighted least-squares fix of :mod:`urbannav.gnss.receiver`, and the horizontal protection
level (JAX, static shapes: the ``ns`` satellites are padded rows with a mask; issue 33,
MODELS.md section 9).

Model (linearised at the fix): ``y = G x + f + eps``, ``eps ~ N(0, W^-1)``, ``W = diag(1 /
sigma_i^2)`` on the ``n`` used rows, ``x = [x_N, x_E, h, clock]`` (one receiver clock: 4
unknowns; a second constellation clock would make it 5 and the degrees of freedom ``n - 5``,
which this receiver does not have). With ``P = (G^T W G)^-1``, ``S = P G^T W`` (4 x ns, the
estimator), ``H = G S`` (the hat matrix) and the residuals ``r = (I - H) y``:

- Test statistic: ``T = r^T W r`` (the weighted sum of squared residuals). Without a fault
  ``T ~ chi2(n - 4)``; the test fails when ``T > chi2_{1 - p_fa}(n - 4)`` (false-alarm
  probability ``p_fa``). A bias ``b`` on satellite ``i`` makes ``T ~ ncx2(n - 4, lambda_i)``
  with ``lambda_i = b^2 (1 - H_ii) / sigma_i^2`` (``W (I - H)`` is symmetric and idempotent in
  the ``W`` metric: ``r^T W r = b^2 [W (I - H)]_ii``); ``1 - H_ii`` is the satellite's
  redundancy.
- Exclusion (RTKLIB ``raim_fde`` repeats the test without each satellite; here, the classical
  form): the normalised residual ``w_i = r_i / sqrt(C_ii)``, ``C = W^-1 - G P G^T`` the residual
  covariance; the satellite of largest ``|w_i|`` is excluded, the fix recomputed and tested
  again, while the test fails and at least 5 satellites would remain (``n >= 6`` before the
  exclusion), at most ``max_exclude`` times (a fixed-length ``lax.scan``).
- ``flagged``: the final test fails (nothing more can be excluded, or the exclusion budget is
  spent): the fix must not be used.
- Horizontal protection level, slope based (Brown & Chin 1997, "GPS RAIM: calculation of
  thresholds and protection radius using chi-square methods - a geometric approach"; weighted
  form Walter & Enge 1995, "Weighted RAIM for precision approach", ION GPS): the horizontal
  slope of satellite ``i``, ``HSlope_i = sqrt(S_Ni^2 + S_Ei^2) sigma_i / sqrt(1 - H_ii)``, is
  the horizontal position error per unit ``sqrt(lambda)`` of a bias on it;
  ``HPL = max_i HSlope_i * p_bias(n - 4)``, ``p_bias = sqrt(lambda_md)`` with
  ``lambda_md`` solving ``ncx2.cdf(chi2_{1 - p_fa}(dof), dof, lambda_md) = p_md`` (the missed-
  detection probability, default 1e-3): a bias on the worst satellite large enough to push the
  error past the HPL is detected with probability at least ``1 - p_md`` (the noise's own
  horizontal error is not added: Brown's "approximate radial-error protected").

The thresholds and ``p_bias`` depend on the degrees of freedom only: :func:`raim_tables` makes
them at set-up (SciPy) for ``dof = 0 .. ns - 4`` as arrays (a pytree: traced data, so a study
that varies ``p_fa`` or ``p_md`` compiles one program); dof 0 has an infinite threshold (no test,
``available`` False).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.receiver import Fix, geometry_matrix, wls_fix

_TINY = 1e-12


class RaimTables(NamedTuple):
    """Per degree of freedom ``d = 0 .. ns - 4`` (arrays ``(ns - 3,)``): the chi-square
    threshold on ``T`` (``inf`` at ``d = 0``) and ``p_bias = sqrt(lambda_md)`` (``inf`` at 0)."""

    threshold: jnp.ndarray
    p_bias: jnp.ndarray


def check_probability(p, field: str):
    if not (isinstance(p, int | float | np.number) and np.isfinite(p) and 0.0 < p < 1.0):
        raise InputError("a probability must be in (0, 1)", field=field, value=p)
    return float(p)


def raim_tables(ns: int, p_fa: float = 1e-3, p_md: float = 1e-3, dtype=jnp.float64):
    """:class:`RaimTables` for ``ns`` satellite rows (set-up, SciPy; module doc)."""
    from scipy import optimize, stats

    p_fa = check_probability(p_fa, "p_fa")
    p_md = check_probability(p_md, "p_md")
    nd = max(int(ns) - 3, 1)
    thr = np.full(nd, np.inf)
    pb = np.full(nd, np.inf)
    for d in range(1, nd):
        thr[d] = stats.chi2.isf(p_fa, d)
        if stats.chi2.cdf(thr[d], d) <= p_md:  # p_md >= 1 - p_fa: no bias needed
            pb[d] = 0.0
            continue

        def f(lam, d=d):
            return stats.ncx2.cdf(thr[d], d, lam) - p_md

        hi = 10.0
        while f(hi) > 0:
            hi *= 2.0
        pb[d] = np.sqrt(optimize.brentq(f, 1e-12, hi, xtol=1e-12, rtol=1e-12))
    return RaimTables(jnp.asarray(thr, dtype), jnp.asarray(pb, dtype))


class RaimResult(NamedTuple):
    """RAIM FDE output (one epoch; ``vmap`` for batches).

    ``fix``: the WLS fix on the satellites kept; ``used (ns,)``: the satellites in it;
    ``excluded (ns,)``: received satellites excluded; ``test_stat ()``: ``T`` of the final fix;
    ``threshold ()``: its chi-square threshold; ``dof ()`` int; ``available ()``: dof >= 1 (a
    test was possible); ``detected ()``: the first test (all received satellites) failed;
    ``flagged ()``: the final test fails; ``hpl_m ()``: horizontal protection level of the
    final geometry (``inf`` without a test); ``norm_resid (ns,)``: normalised residuals of the
    final fix (0 on unused rows)."""

    fix: Fix
    used: jnp.ndarray
    excluded: jnp.ndarray
    test_stat: jnp.ndarray
    threshold: jnp.ndarray
    dof: jnp.ndarray
    available: jnp.ndarray
    detected: jnp.ndarray
    flagged: jnp.ndarray
    hpl_m: jnp.ndarray
    norm_resid: jnp.ndarray


class _Stats(NamedTuple):
    stat: jnp.ndarray
    thr: jnp.ndarray
    dof: jnp.ndarray
    fail: jnp.ndarray
    norm: jnp.ndarray
    hpl: jnp.ndarray


def fix_statistics(fix: Fix, sat, sigma_m, mask, tables: RaimTables) -> _Stats:
    """Test statistic, threshold, normalised residuals and HPL of a fix (module doc)."""
    dt = fix.resid_m.dtype
    sig = jnp.asarray(sigma_m, dt)
    w = jnp.where(mask, 1.0 / sig**2, 0.0)
    G = geometry_matrix(sat, fix.pos_m)
    P = fix.cov
    S = P @ (G * w[:, None]).T  # (4, ns)
    h_ii = jnp.sum(G * S.T, axis=-1)  # diag(G S)
    red = jnp.where(mask, jnp.maximum(1.0 - h_ii, _TINY), 1.0)
    r = jnp.where(mask, fix.resid_m, 0.0)
    stat = jnp.sum(w * r * r)
    nd = tables.threshold.shape[0]
    dof = jnp.clip(fix.n_used - 4, 0, nd - 1)
    thr = tables.threshold[dof]
    avail = dof >= 1
    fail = avail & (stat > thr)
    c_ii = sig**2 * red  # C = W^-1 - G P G^T: C_ii = sigma_i^2 (1 - H_ii)
    norm = jnp.where(mask, r / jnp.sqrt(c_ii), 0.0)
    hslope = jnp.sqrt(S[0] ** 2 + S[1] ** 2) * sig / jnp.sqrt(red)
    hslope = jnp.where(mask, hslope, 0.0)
    hpl = jnp.where(avail, jnp.max(hslope) * tables.p_bias[dof], jnp.inf)
    return _Stats(stat, thr, dof, fail, norm, hpl)


def raim_fde(sat, rho, sigma_m, mask, tables: RaimTables, *, x0=None, n_iter: int = 6,
             reduced: bool = False, max_exclude: int | None = None,
             enabled=True) -> RaimResult:  # fmt: skip
    """RAIM FDE on :func:`~urbannav.gnss.receiver.wls_fix` of ``sat (ns, 3)``, ``rho (ns,)``,
    ``sigma_m (ns,)``, ``mask (ns,)`` (module doc), with ``tables`` from :func:`raim_tables`.
    Each fit starts from the previous one (the first from ``x0``) with ``n_iter`` Gauss-Newton
    steps; the first fit is exactly ``wls_fix(sat, rho, sigma_m, mask, x0, n_iter, reduced)``.
    ``max_exclude`` (static; default ``ns - 5``) bounds the exclusions. ``enabled`` (bool,
    may be traced): False excludes nothing (the fix is then exactly the first fit; the tests
    are still reported), so one program serves a receiver with and without FDE."""
    mask = jnp.asarray(mask, bool)
    ns = mask.shape[0]
    k_max = max(ns - 5, 0) if max_exclude is None else int(max_exclude)

    def fit(x, m):
        return wls_fix(sat, rho, sigma_m, m, x0=x, n_iter=n_iter, reduced=reduced)

    fix0 = fit(x0, mask)
    st0 = fix_statistics(fix0, sat, sigma_m, mask, tables)

    def step(carry, _):
        m, fix, st = carry
        can = enabled & st.fail & (fix.n_used >= 6)
        worst = jnp.argmax(jnp.where(m, jnp.abs(st.norm), -1.0))
        m_new = jnp.where(can, m & (jnp.arange(ns) != worst), m)
        x = jnp.concatenate([fix.pos_m, fix.clock_m[None]])
        fix_new = fit(x, m_new)
        st_new = fix_statistics(fix_new, sat, sigma_m, m_new, tables)

        def keep(new, old):
            return jax.tree_util.tree_map(lambda u, v: jnp.where(can, u, v), new, old)

        return (m_new, keep(fix_new, fix), keep(st_new, st)), None

    (m, fix, st), _ = jax.lax.scan(step, (mask, fix0, st0), None, length=k_max)
    return RaimResult(
        fix=fix, used=m, excluded=mask & ~m, test_stat=st.stat, threshold=st.thr, dof=st.dof,
        available=st.dof >= 1, detected=st0.fail, flagged=st.fail, hpl_m=st.hpl,
        norm_resid=st.norm,
    )  # fmt: skip
