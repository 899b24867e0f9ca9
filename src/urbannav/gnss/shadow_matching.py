"""3D-mapping-aided shadow matching (issue 33, MODELS.md section 9): candidate receiver
positions on a grid across (and along) the street around a prior position, each scored by how
well the line of sight predicted there from the city model agrees with which satellites are
received strongly (Groves 2011, "Shadow matching: a new GNSS positioning technique for urban
canyons", J. Navigation 64(3); Wang, Groves & Ziebart 2013, "GNSS shadow matching: improving
urban positioning accuracy using a 3D city model with optimized visibility scoring scheme",
Navigation 60(3)). JAX, static shapes; ``vmap`` over the candidates and the satellites, the ray
test :func:`urbannav.gnss.visibility.ray_clear` as in :mod:`urbannav.gnss.nlos_prediction`.

Candidates (set-up, NumPy, :func:`make_grid`): offsets ``a_j`` across and ``l_j`` along the
street, ``a_j = k da`` for ``|k da| <= half_width_m`` (and likewise along), ordered by distance
from the prior (so that among equal scores the one nearest the prior is the best). With the
street's azimuth ``psi`` (from north; unit along ``t = (cos psi, sin psi)`` in ``(x_N, x_E)``,
across ``n = (-sin psi, cos psi)``, positive to the right of ``t``) the candidate positions are
``p_j = prior + a_j n + l_j t`` at the prior's height.

Predicted line of sight of satellite ``i`` (local position ``s_i``) at ``p_j``: exact direction
``u_ij = (s_i - p_j) / |s_i - p_j|``, ``LOS_ij = ray_clear(p_j, u_ij) and u_ij,h > 0``.
A candidate inside a building (:func:`~urbannav.gnss.visibility.inside_building`) cannot be the
receiver's and is excluded (score ``-inf``, weight 0).

Observation ``o_i`` in {0, 1}: satellite ``i`` received with a high C/N0 (``C/N0_i >
threshold``, :func:`observed_from_cn0`, or a given bool vector). Only the satellites in use
``m_i`` count (above the elevation mask at the prior and, when given, ``use``: healthy, tracked
by the receiver's channels). A probabilistic scoring in the spirit of Wang, Groves & Ziebart
(2013): ``alpha = P(o = 1 | LOS)`` (a direct signal is received strongly), ``beta = P(o = 1 |
NLOS)`` (a blocked one still is, through a strong reflection or diffraction), ``0 < beta <
alpha < 1`` for the score to favour agreement (not enforced: a study may vary them; they must
be in (0, 1)). Satellites independent given the position, the log-likelihood of candidate j:

    L_j = sum_i m_i [ o_i log q_ij + (1 - o_i) log(1 - q_ij) ],  q_ij = alpha if LOS_ij else beta

Posterior over the grid with a uniform prior on the candidates outside buildings:
``w_j = v_j exp(L_j - max_k L_k) / sum_k v_k exp(L_k - max_k L_k)`` (``v_j`` outside a
building). Outputs: the best candidate ``argmax_j L_j`` (ties: nearest the prior), the weighted
mean ``sum_j w_j p_j``, the across-street mean ``abar = sum_j w_j a_j`` and variance
``sum_j w_j (a_j - abar)^2``, the ``(across, along)`` covariance and the horizontal ``(x_N,
x_E)`` covariance ``R C R^T``, ``R = [n t]``. These are the discrete grid's moments: with the
posterior on one candidate they are 0, so a filter fusing the mean as a fix should add at
least the grid's quantisation ``da^2 / 12`` (and ``dl^2 / 12`` along). With every satellite
predicted alike at every candidate the posterior is flat and the covariance is the grid's own
(``mean_j (a_j - mean a)^2``). When every candidate is inside a building, ``ok`` is False and
the weights are uniform over the grid (the outputs are then meaningless).

Cost: ``m x ns`` ray tests per epoch (a 21 x 5 grid at 1 m x 4 m with 12 satellites: 1260).
It needs the city model and enough satellites whose visibility differs across the street
(several constellations help: Wang, Groves & Ziebart report better across-street accuracy with
GPS + GLONASS than with GPS alone).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.frames import az_el
from urbannav.gnss.visibility import Scene, inside_building, ray_clear


class ShadowGrid(NamedTuple):
    """Candidate offsets (set-up, NumPy): ``across_m (m,)``, ``along_m (m,)`` (ordered by
    distance from the prior), and the spacings ``spacing_across_m``, ``spacing_along_m``."""

    across_m: np.ndarray
    along_m: np.ndarray
    spacing_across_m: float
    spacing_along_m: float


def _positive(x, field):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=field, value=x) from None
    if not (np.isfinite(v) and v > 0):
        raise InputError("must be > 0", field=field, value=x)
    return v


def _non_negative(x, field):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=field, value=x) from None
    if not (np.isfinite(v) and v >= 0):
        raise InputError("must be >= 0", field=field, value=x)
    return v


def _axis(half, spacing):
    k = int(np.floor(half / spacing + 1e-9))
    return spacing * np.arange(-k, k + 1, dtype=float)


def make_grid(half_width_m: float, spacing_m: float, half_length_m: float = 0.0,
              spacing_along_m: float | None = None) -> ShadowGrid:  # fmt: skip
    """The candidate grid: across offsets ``k spacing_m``, ``|k spacing_m| <= half_width_m``;
    along offsets likewise with ``spacing_along_m`` (default ``spacing_m``) up to
    ``half_length_m`` (0: one row across the street). Sorted by distance from the prior
    (stable, across before along). Non-positive spacings or widths raise ``InputError``."""
    da = _positive(spacing_m, "spacing_m")
    w = _non_negative(half_width_m, "half_width_m")
    hl = _non_negative(half_length_m, "half_length_m")
    dl = da if spacing_along_m is None else _positive(spacing_along_m, "spacing_along_m")
    A, L = np.meshgrid(_axis(w, da), _axis(hl, dl), indexing="ij")
    a, l_ = A.ravel(), L.ravel()
    order = np.lexsort((np.abs(l_), np.abs(a), a**2 + l_**2))
    return ShadowGrid(a[order], l_[order], da, dl)


def check_probabilities(p_high_los, p_high_nlos):
    """``(alpha, beta)`` as floats; each must be in (0, 1) (``InputError`` naming the field)."""
    out = []
    for v, f in ((p_high_los, "p_high_los"), (p_high_nlos, "p_high_nlos")):
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError("must be a number", field=f, value=v) from None
        if not (np.isfinite(x) and 0.0 < x < 1.0):
            raise InputError("must be a probability in (0, 1)", field=f, value=v)
        out.append(x)
    return tuple(out)


def observed_from_cn0(cn0_dbhz, threshold_dbhz):
    """``o_i = C/N0_i > threshold`` (a satellite not tracked: pass ``-inf``). NaN C/N0 or a
    non-finite threshold raise ``InputError`` when the values are concrete (set-up)."""
    if not isinstance(cn0_dbhz, jax.core.Tracer) and np.any(np.isnan(np.asarray(cn0_dbhz))):
        raise InputError("C/N0 must not be NaN (use -inf for an untracked satellite)",
                         field="cn0_dbhz", value=np.asarray(cn0_dbhz).tolist())  # fmt: skip
    if not isinstance(threshold_dbhz, jax.core.Tracer):
        _finite(threshold_dbhz, "cn0_threshold_dbhz")
    return jnp.asarray(cn0_dbhz) > threshold_dbhz


def _finite(x, field):
    a = np.asarray(x, float)
    if not np.all(np.isfinite(a)):
        raise InputError("must be finite", field=field, value=a.tolist())
    return a


def candidate_points(prior_m, street_azimuth_rad, across_m, along_m):
    """``p_j = prior + a_j n + l_j t`` ``(m, 3)`` (module doc; ``t = (cos psi, sin psi, 0)``,
    ``n = (-sin psi, cos psi, 0)``)."""
    prior_m = jnp.asarray(prior_m)
    dt = prior_m.dtype
    c, s = jnp.cos(street_azimuth_rad), jnp.sin(street_azimuth_rad)
    t = jnp.stack([c, s, jnp.zeros_like(c)]).astype(dt)
    n = jnp.stack([-s, c, jnp.zeros_like(c)]).astype(dt)
    a = jnp.asarray(across_m, dt)[:, None]
    l_ = jnp.asarray(along_m, dt)[:, None]
    return prior_m[None, :] + a * n[None, :] + l_ * t[None, :]


def predicted_los(scene: Scene, points_m, sat):
    """``(LOS (m, ns) bool, inside (m,) bool)`` at the candidates ``points_m (m, 3)`` for the
    satellites ``sat (ns, 3)`` (module doc)."""

    def at_point(p):
        d = jnp.asarray(sat, p.dtype) - p[None, :]
        u = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        clear = jax.vmap(lambda uu: ray_clear(scene, p, uu))(u) & (u[:, 2] > 0)
        return clear, inside_building(scene, p)

    return jax.vmap(at_point)(jnp.asarray(points_m))


def log_likelihood(los, observed, use, p_high_los, p_high_nlos):
    """``L_j = sum_i m_i [o_i log q_ij + (1 - o_i) log(1 - q_ij)]``, ``q_ij = alpha`` where
    ``los (m, ns)`` else ``beta``; ``observed (ns,)``, ``use (ns,)`` bool. Returns ``(m,)``."""
    dt = jnp.result_type(float)
    a = jnp.asarray(p_high_los, dt)
    b = jnp.asarray(p_high_nlos, dt)
    o = jnp.asarray(observed, bool)[None, :]
    q = jnp.where(los, a, b)
    ll = jnp.where(o, jnp.log(q), jnp.log1p(-q))
    return jnp.sum(jnp.where(jnp.asarray(use, bool)[None, :], ll, 0.0), axis=-1)


class ShadowMatch(NamedTuple):
    """Shadow-matching result (module doc). Per candidate ``(m,)``: ``loglik`` (``-inf``
    inside a building), ``weights``, ``valid`` (outside every building); ``points_m (m, 3)``;
    ``los (m, ns)`` predicted; ``use (ns,)`` satellites scored; ``best_index ()``, ``best_m
    (3,)``, ``best_across_m ()``; ``mean_m (3,)``; ``across_mean_m ()``, ``across_var_m2 ()``
    (offsets from the prior); ``cov_street_m2 (2, 2)`` in (across, along); ``cov_ne_m2 (2, 2)``
    in (x_N, x_E); ``n_valid ()``; ``ok ()`` (some candidate is outside the buildings)."""

    loglik: jnp.ndarray
    weights: jnp.ndarray
    valid: jnp.ndarray
    points_m: jnp.ndarray
    los: jnp.ndarray
    use: jnp.ndarray
    best_index: jnp.ndarray
    best_m: jnp.ndarray
    best_across_m: jnp.ndarray
    mean_m: jnp.ndarray
    across_mean_m: jnp.ndarray
    across_var_m2: jnp.ndarray
    cov_street_m2: jnp.ndarray
    cov_ne_m2: jnp.ndarray
    n_valid: jnp.ndarray
    ok: jnp.ndarray


def shadow_match(scene: Scene, prior_m, street_azimuth_rad, sat, observed, grid: ShadowGrid,
                 *, p_high_los=0.9, p_high_nlos=0.2, use=None,
                 mask_deg: float = 10.0) -> ShadowMatch:  # fmt: skip
    """Score the candidates of ``grid`` around ``prior_m (3,)`` on a street of azimuth
    ``street_azimuth_rad`` against ``observed (ns,)`` bool (received with high C/N0) for the
    satellites at local positions ``sat (ns, 3)``; ``use (ns,)`` bool restricts the satellites
    scored (with the elevation mask ``mask_deg`` at the prior). Pure JAX (``jit``/``vmap``
    over epochs); the probabilities and the street azimuth may be traced. Concrete bad inputs
    (a probability outside (0, 1), NaN in the prior, satellites or azimuth) raise
    ``InputError`` naming the field. See the module doc for the maths."""
    for x, f in ((prior_m, "prior_m"), (sat, "sat"), (street_azimuth_rad, "street_azimuth_rad"),
                 (mask_deg, "mask_deg")):  # fmt: skip
        if not isinstance(x, jax.core.Tracer):
            _finite(x, f)
    if not any(isinstance(p, jax.core.Tracer) for p in (p_high_los, p_high_nlos)):
        check_probabilities(p_high_los, p_high_nlos)
    if not isinstance(observed, jax.core.Tracer):
        ob = np.asarray(observed)
        if ob.dtype.kind == "f" and np.any(np.isnan(ob)):
            raise InputError("must not be NaN", field="observed", value=ob.tolist())
    prior_m = jnp.asarray(prior_m, jnp.result_type(float))
    dt = prior_m.dtype
    sat = jnp.asarray(sat, dt)
    pts = candidate_points(prior_m, jnp.asarray(street_azimuth_rad, dt), grid.across_m,
                           grid.along_m)  # fmt: skip
    los, inside = predicted_los(scene, pts, sat)
    d0 = sat - prior_m[None, :]
    _, el = az_el(d0 / jnp.linalg.norm(d0, axis=-1, keepdims=True))
    m_use = el > jnp.deg2rad(jnp.asarray(mask_deg, dt))
    if use is not None:
        m_use &= jnp.asarray(use, bool)
    ll = log_likelihood(los, observed, m_use, p_high_los, p_high_nlos)
    valid = ~inside
    n_valid = jnp.sum(valid)
    ok = n_valid > 0
    ll = jnp.where(valid, ll, -jnp.inf)
    best = jnp.argmax(ll)  # the first maximum: candidates are ordered by distance from prior
    top = jnp.where(ok, ll[best], 0.0)
    w = jnp.where(valid, jnp.exp(ll - top), 0.0)
    w = jnp.where(ok, w / jnp.where(ok, jnp.sum(w), 1.0), jnp.full_like(w, 1.0 / w.shape[0]))
    A = jnp.stack([jnp.asarray(grid.across_m, dt), jnp.asarray(grid.along_m, dt)], -1)  # (m, 2)
    mean_al = w @ A
    dA = A - mean_al[None, :]
    cov = (w[:, None] * dA).T @ dA
    psi = jnp.asarray(street_azimuth_rad, dt)
    c, s = jnp.cos(psi), jnp.sin(psi)
    R = jnp.stack([jnp.stack([-s, c]), jnp.stack([c, s])], -1)  # columns n, t in (x_N, x_E)
    return ShadowMatch(
        loglik=ll, weights=w, valid=valid, points_m=pts, los=los, use=m_use,
        best_index=best, best_m=pts[best], best_across_m=A[best, 0],
        mean_m=w @ pts, across_mean_m=mean_al[0], across_var_m2=cov[0, 0],
        cov_street_m2=cov, cov_ne_m2=R @ cov @ R.T, n_valid=n_valid, ok=ok,
    )  # fmt: skip
