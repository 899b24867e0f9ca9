"""Shadow matching as a position measurement of the gnss receiver (issue 33, item 4;
``[sensors.NAME] shadow_matching = true``, loose coupling; MODELS.md section 9): the receiver's
WLS fix is combined with the across-street position that shadow matching
(:mod:`urbannav.gnss.shadow_matching`; Groves 2011; Wang, Groves & Ziebart 2013) infers from
which satellites arrive with a high C/N0, and the combination is the sensor's 3-row fix with
its own covariance (so every estimator fuses it unchanged, :mod:`urbannav.gnss.coupling`).

At each acquisition, with the filter's prior ``N(mu, Sigma)`` (its ``x_N, x_E, h`` block):

1. street azimuth ``psi`` from the city near the prior (:func:`street_azimuth`): the wall
   nearest to ``mu`` by perpendicular distance among those ``mu`` faces (the foot of the
   perpendicular inside the segment), its direction ``atan2(e_E, e_N)``; where no wall is
   faced (an intersection, open ground) the prior's heading ``psi`` (state 9);
2. scored satellites: the ``N_SCORED`` healthy satellites highest at the prior (of every
   constellation in use; a receiver measures the C/N0 of all it tracks, not just the
   ``max_sats`` of its fix), the elevation mask at the prior;
3. observation (the simulated C/N0 classification, drawn at the TRUE position ``p`` from the
   scorer's own model): ``o_i ~ Bernoulli(ALPHA)`` if the direct ray from ``p`` is clear
   (:func:`urbannav.gnss.visibility.ray_clear`), else ``Bernoulli(BETA)`` (a blocked signal
   still strong through a reflection or diffraction), from ``fold_in(key, 33)`` so the
   pseudorange noise draws are those of the receiver without shadow matching;
4. candidates ``mu + a_j n``, ``a_j = -W .. W`` step ``da`` (``GRID``: one row across the
   street, ``W = HALF_WIDTH_M``, ``da = SPACING_M``), scored by
   :func:`urbannav.gnss.shadow_matching.shadow_match` (uniform prior on the candidates outside
   the buildings, so the estimate is the likelihood's, not the filter's prior again);
5. across-street estimate ``a_sm = abar`` with variance ``s^2 = var_a + da^2 / 12`` (the
   posterior's discrete moments plus the grid's quantisation). Along the street shadow
   matching gives no information here (one row; in a canyon the shadow edges run along the
   street): its information matrix in ``(x_N, x_E, h)`` is rank one, ``I_sm = n n^T / s^2``,
   ``n = (-sin psi, cos psi, 0)``;
6. used only when informative and covered: ``shadow_matching`` on (traced), some candidate
   outside the buildings, the prior's across-street sd ``sqrt(n^T Sigma n) <= W / 3`` (the grid
   spans +-3 sd) and the posterior mass on the grid's two outermost candidates per side
   (``|a_j| > W - 2 da``) below ``EDGE_MASS`` (the truth is not beyond the grid, and the
   likelihood is not flat over an unbounded street);
7. fusion with the fix ``N(x_f, P_f)`` as two independent Gaussian estimates, information form
   ``P = (P_f^-1 + I_sm)^-1``, ``x = P (P_f^-1 x_f + I_sm x_sm)``, computed as the equivalent
   one-row update with ``H = n^T``: ``K = P_f H^T / (H P_f H^T + s^2)``, ``x = x_f + K (a_sm + n^T
   mu - H x_f)``, ``P = P_f - K H P_f`` (on the fix's 4 x 4 ``[x_N, x_E, h, clock]``; no
   inverse, float32-safe). The vertical gets no information of its own (only through the
   fix's correlations). An invalid fix stays invalid.

Diagnostics (``DIAGNOSTICS``): ``sm_candidates`` (candidates outside the buildings),
``sm_across_sigma_m`` (``s``), ``sm_used`` (1 when the estimate was fused); all NaN with
``shadow_matching`` false.

Needs: a city with buildings (refused otherwise, :func:`check`), loose coupling (tight: refused),
the satellites of every constellation in use (two constellations give more shadow edges).
Costs ``GRID`` size x ``N_SCORED`` = 25 x 24 = 600 ray tests per acquisition (each over all
walls), and ``N_SCORED`` more for the observation.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import Field

from urbannav.errors import InputError
from urbannav.gnss.frames import az_el
from urbannav.gnss.orbits import sat_local
from urbannav.gnss.receiver import Fix
from urbannav.gnss.shadow_matching import make_grid, shadow_match
from urbannav.gnss.visibility import ray_clear
from urbannav.states import STATE_INDEX

ALPHA = 0.9  #: P(high C/N0 | LOS), the scorer's and the simulated classification's
BETA = 0.2  #: P(high C/N0 | NLOS)
HALF_WIDTH_M = 12.0
SPACING_M = 1.0
GRID = make_grid(HALF_WIDTH_M, SPACING_M)
N_SCORED = 24
EDGE_MASS = 0.05
_POS = (STATE_INDEX["x_N"], STATE_INDEX["x_E"], STATE_INDEX["h"])
_PSI = STATE_INDEX["psi"]

SCHEMA: dict[str, tuple[Any, Any]] = {
    "shadow_matching": (
        bool | None,
        Field(
            None,
            description="gnss: fuse a shadow-matching across-street position with the fix "
            "(loose coupling, needs buildings); unset: none",
        ),
    ),
}
DIAGNOSTICS = ("sm_candidates", "sm_across_sigma_m", "sm_used")


class SmEstimate(NamedTuple):
    """One acquisition's shadow-matching estimate: ``h (4,)`` the row ``[n, 0]`` on ``[x_N,
    x_E, h, clock]``, ``z ()`` the across-street coordinate ``n^T p`` it measures, ``var_m2
    ()`` its variance, ``used ()`` bool; ``diagnostics`` the tuple of ``DIAGNOSTICS``. All
    ``None`` (and no diagnostics) without the key: :func:`apply` is then the identity."""

    h: Any = None
    z: Any = None
    var_m2: Any = None
    used: Any = None
    diagnostics: tuple = ()


def check(p, scene, prefix: str) -> None:
    """Set-up refusals (``InputError`` naming ``PREFIX.shadow_matching``): tight coupling, a
    city without buildings. ``p``: the :class:`~urbannav.sensors.types.gnss.GnssParams` (or a
    model's parameters that reuse the receiver's binding without the option: none to check)."""
    if not getattr(p, "shadow_matching", None):
        return
    field = f"{prefix}.shadow_matching"
    if p.coupling == "tight":
        raise InputError("shadow matching is fused with the receiver's fix: loose coupling "
                         "only", field=field, value=True)  # fmt: skip
    if not np.any(np.asarray(scene.wall_mask)):
        raise InputError("shadow matching without a city model (the city has no buildings)",
                         field=field, value=True)  # fmt: skip


def options(p) -> dict:
    """The traced flag for ``GnssOptions.shadow`` (nothing without the key)."""
    return {} if p.shadow_matching is None else {"shadow": jnp.asarray(bool(p.shadow_matching))}


def structure(p):
    """What the compiled program depends on: whether the key is set, not its value."""
    return None if p.shadow_matching is None else True


def names(p) -> tuple[str, ...]:
    """The diagnostics the key adds (module doc)."""
    return () if p.shadow_matching is None else DIAGNOSTICS


def street_azimuth(scene, xy, fallback_rad):
    """Street azimuth (rad from north) at ``xy (2,)`` from the nearest faced wall (module doc,
    step 1), ``fallback_rad`` where none is faced."""
    a, e = scene.wall_a, scene.wall_e
    t = jnp.sum((xy[None, :] - a) * e, -1) / jnp.maximum(scene.wall_len2, 1e-12)
    d2 = jnp.sum((a + t[:, None] * e - xy[None, :]) ** 2, -1)
    faced = scene.wall_mask & (t > 0.0) & (t < 1.0)
    d2 = jnp.where(faced, d2, jnp.inf)
    j = jnp.argmin(d2)
    return jnp.where(jnp.any(faced), jnp.arctan2(e[j, 1], e[j, 0]), fallback_rad)


def _cast(tree, dtype):
    def f(v):
        v = jnp.asarray(v)
        return v.astype(dtype) if jnp.issubdtype(v.dtype, jnp.floating) else v

    return type(tree)(*[f(v) for v in tree])


def _estimate(scene, sat, healthy, pos, mu, cov, psi_prior, key, mask_deg, dtype):
    """Steps 1-6 of the module doc: ``(h (4,), z, var, used-but-for-the-flag, diagnostics)``."""
    psi = street_azimuth(scene, mu[:2], psi_prior)
    d0 = sat - mu[None, :]
    _, el = az_el(d0 / jnp.linalg.norm(d0, axis=-1, keepdims=True))
    k = min(N_SCORED, sat.shape[0])
    _, idx = jax.lax.top_k(jnp.where(healthy, el, -jnp.inf), k)
    s = sat[idx]
    d = s - pos[None, :]
    u = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    los = jax.vmap(lambda uu: ray_clear(scene, pos, uu))(u) & (u[:, 2] > 0)
    q = jnp.where(los, jnp.asarray(ALPHA, dtype), jnp.asarray(BETA, dtype))
    obs = jax.random.uniform(jax.random.fold_in(key, 33), (k,), dtype) < q
    sm = shadow_match(scene, mu, psi, s, obs, GRID, p_high_los=ALPHA, p_high_nlos=BETA,
                      use=healthy[idx], mask_deg=mask_deg)  # fmt: skip
    c, sn = jnp.cos(psi), jnp.sin(psi)
    n3 = jnp.stack([-sn, c, jnp.zeros_like(c)]).astype(dtype)
    var = sm.across_var_m2 + jnp.asarray(SPACING_M**2 / 12.0, dtype)
    edge = jnp.abs(jnp.asarray(GRID.across_m, dtype)) > HALF_WIDTH_M - 2.0 * SPACING_M + 1e-6
    covered = n3 @ cov @ n3 <= (HALF_WIDTH_M / 3.0) ** 2
    used = sm.ok & covered & (jnp.sum(jnp.where(edge, sm.weights, 0.0)) < EDGE_MASS)
    h = jnp.concatenate([n3, jnp.zeros(1, dtype)])
    diag = (sm.n_valid.astype(dtype), jnp.sqrt(var).astype(dtype), used.astype(dtype))
    z = (sm.across_mean_m + n3 @ mu).astype(dtype)  # shadow_match works in the default float
    return h, z, var.astype(dtype), used, diag


def prepare(inst, pos, k, key, prior, o, dtype) -> SmEstimate:
    """The acquisition's :class:`SmEstimate` (module doc): ``inst`` the resolved gnss instance,
    ``pos (3,)`` the true position, ``k`` the step, ``prior = (mean (nx,), cov (nx, nx))``,
    ``o`` the traced ``GnssOptions`` (``shadow``, ``mask_deg``). Computed only where
    ``o.shadow`` (``lax.cond``); otherwise NaN diagnostics and ``used`` False."""
    p = inst.extra
    if p.shadow_matching is None:
        return SmEstimate()
    if prior is None:
        raise ValueError(f"sensor {inst.name}: shadow matching needs the filter's prior")
    b = p.bound
    scene = _cast(b.scene, dtype)
    orb = _cast(b.orbits, dtype)
    mean, cov = prior
    ip = jnp.asarray(_POS)
    mu = jnp.asarray(mean, dtype)[ip]
    sig = jnp.asarray(cov, dtype)[ip][:, ip]
    psi0 = jnp.asarray(mean, dtype)[_PSI]

    def on():
        sat = sat_local(orb, jnp.asarray(k, dtype) * jnp.asarray(b.dt_s, dtype), b.origin)
        healthy = jnp.asarray(orb.healthy, bool)
        pos_ = jnp.asarray(pos, dtype)
        return _estimate(scene, sat.astype(dtype), healthy, pos_, mu, sig, psi0, key, o.mask_deg,
                         dtype)  # fmt: skip

    def off():
        nan = jnp.asarray(jnp.nan, dtype)
        return (jnp.zeros(4, dtype), nan, nan, jnp.asarray(False), (nan, nan, nan))

    h, z, var, used, diag = jax.lax.cond(o.shadow, on, off)
    return SmEstimate(h, z, var, used & o.shadow, diag)


def fuse(fix: Fix, h, z, var_m2) -> Fix:
    """The fix combined with a scalar estimate ``z = h^T [p, clock] + v``, ``v ~ N(0,
    var_m2)``, ``h (4,)``: the information form of the module doc (step 7) as a one-row
    update, on the fix's position, clock and 4 x 4 covariance."""
    P = fix.cov
    x = jnp.concatenate([fix.pos_m, fix.clock_m[None]])
    Ph = P @ h
    K = Ph / (h @ Ph + var_m2)
    x = x + K * (z - h @ x)
    P = P - jnp.outer(K, Ph)
    return fix._replace(pos_m=x[:3], clock_m=x[3], cov=0.5 * (P + P.T))


def apply(fix: Fix, est: SmEstimate) -> Fix:
    """The fix the receiver reports: :func:`fuse` where ``est.used`` and the fix is valid,
    else the fix itself (bit for bit); the identity without the key."""
    if est.used is None:
        return fix
    f = fuse(fix, est.h, jnp.where(est.used, est.z, 0.0), jnp.where(est.used, est.var_m2, 1.0))
    use = est.used & fix.valid
    return jax.tree_util.tree_map(lambda a, b: jnp.where(use, a, b), f, fix)
