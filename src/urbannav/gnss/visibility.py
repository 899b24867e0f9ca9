"""Which satellites the aircraft receives in the city: elevation mask, line of sight against
every building, sky bridge and antenna, and single-bounce specular reflections off building
walls (NLOS) with their excess path (JAX; batched over points and satellites, static shapes).

Geometry (local ``(x_N, x_E, h)`` metres; ``u`` the unit vector from the receiver ``p`` to the
satellite, exact per receiver position, not a shared far-field direction):

- Buildings are prisms: footprint polygon from the ground (h = 0) to the roof. A segment
  ``p0 + t d``, ``0 < t < t_max``, is blocked by a wall (a vertical rectangle over footprint
  edge ``a -> a + e``, top ``H``) when its 2D line crosses the edge at
  ``t = (w x e)/(d x e)``, ``r = (w x d)/(d x e)`` in [0, 1] (``w = a - p0``, 2D cross
  products) with ``0 <= h(t) < H``; and by a roof when at ``t_R = (H - h0)/d_h`` the point
  lies inside the footprint (crossing number). A ray that climbs from a point outside every
  building can only enter a prism through a wall, so the line-of-sight ray skips the roof test.
- Sky bridges (boxes along a street-crossing axis) and antennas (square masts): slab test in
  the box's frame (Kay & Kajiya 1986).
- The receiver inside a building (below its roof) receives nothing.
- Reflection (image-source method on vertical wall planes; e.g. Groves 2013, Sec. 10.4):
  for a wall with unit normal ``n`` (horizontal), the signal arrives from the mirrored
  direction ``u_r = u - 2 (u.n) n`` off the point ``R = p + s u_r``, ``s = d_p / (u.n)``,
  ``d_p = (p - a).n``, which must lie on the wall (``0 <= r <= 1``, ``0 <= h_R <= H``) with
  receiver and satellite on the same side (``d_p (u.n) > 0``), and both legs (``p -> R`` with
  roofs, ``R -> satellite``) unobstructed by anything but that wall. Its excess path over
  the direct path (far field, satellite at 20,000 km) is ``|R - p| - (R - p).u = 2 |d_p| |u.n|
  = 2 d cos(el) |cos(az - az_n)|`` (MODELS.md section 3). Among the reflections that reach the
  receiver the shortest one is taken. To keep the cost ``O(K nw)`` instead of ``O(nw^2)``, the
  legs are tested only for the ``max_reflectors = K`` geometric candidates of least excess
  path (``None``: every wall, exact). Reflections off roofs, the ground, bridges and masts,
  diffraction, and multipath on line-of-sight signals are not modelled.

Functions take a :class:`Scene` (the city as JAX arrays, :func:`scene_from_city`, built once
at set-up) and are pure: ``jax.jit``/``vmap`` them freely.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError
from urbannav.gnss.frames import az_el

_TINY = 1e-12
NLOS_OPTIONS = ("exclude", "reflect")


class Scene(NamedTuple):
    """Obstacles of a City as arrays (walls ``nw``, buildings ``nb``, bridges ``nr``,
    antennas ``na``); padded entries are masked."""

    wall_a: jnp.ndarray  # (nw, 2) start of the footprint edge [x_N, x_E]
    wall_e: jnp.ndarray  # (nw, 2) edge vector
    wall_n: jnp.ndarray  # (nw, 2) unit normal (either side)
    wall_len2: jnp.ndarray  # (nw,) |e|^2
    wall_top: jnp.ndarray  # (nw,) roof height of the wall's building
    wall_mask: jnp.ndarray  # (nw,) bool
    wall_bldg: jnp.ndarray  # (nw,) int32 building index, nb for padding
    bldg_top: jnp.ndarray  # (nb,) roof heights
    bridge_c: jnp.ndarray  # (nr, 2) centre
    bridge_t: jnp.ndarray  # (nr, 2) unit axis
    bridge_n: jnp.ndarray  # (nr, 2) unit across
    bridge_lo: jnp.ndarray  # (nr, 3) box in (axis, across, h)
    bridge_hi: jnp.ndarray  # (nr, 3)
    bridge_mask: jnp.ndarray  # (nr,)
    ant_lo: jnp.ndarray  # (na, 3) box in (x_N, x_E, h)
    ant_hi: jnp.ndarray  # (na, 3)
    ant_mask: jnp.ndarray  # (na,)


def scene_from_city(city, dtype=jnp.float64) -> Scene:
    """The :class:`Scene` of a :class:`~urbannav.city.model.City` (set-up, NumPy -> JAX)."""
    a = np.asarray(city.wall_p0, float)
    e = np.asarray(city.wall_p1, float) - a
    len2 = np.sum(e * e, axis=-1)
    ln = np.sqrt(np.maximum(len2, 1e-300))
    n = np.stack([-e[:, 1], e[:, 0]], axis=-1) / ln[:, None]
    mask = np.asarray(city.wall_mask, bool) & (len2 > 1e-12)
    nb = int(np.asarray(city.bldg_mask).shape[0])
    wb = np.where(mask, np.asarray(city.wall_bldg), nb).astype(np.int32)
    b0 = np.asarray(city.bridge_p0, float)
    b1 = np.asarray(city.bridge_p1, float)
    ax = b1 - b0
    blen = np.linalg.norm(ax, axis=-1)
    t = ax / np.where(blen > 0, blen, 1.0)[:, None]
    nn = np.stack([-t[:, 1], t[:, 0]], axis=-1)
    hw = 0.5 * np.asarray(city.bridge_width_m, float)
    blo = np.stack([-0.5 * blen, -hw, np.asarray(city.bridge_bottom_m, float)], -1)
    bhi = np.stack([0.5 * blen, hw, np.asarray(city.bridge_top_m, float)], -1)
    xy = np.asarray(city.antenna_xy, float)
    r = np.asarray(city.antenna_radius_m, float)[:, None]
    alo = np.concatenate([xy - r, np.asarray(city.antenna_base_m, float)[:, None]], -1)
    ahi = np.concatenate([xy + r, np.asarray(city.antenna_top_m, float)[:, None]], -1)
    # dtype None: NumPy float64 (set-up tables that the engine casts to its own dtype)
    f = (lambda x: np.asarray(x, float)) if dtype is None else (lambda x: jnp.asarray(x, dtype))
    b = np.asarray if dtype is None else jnp.asarray
    return Scene(
        wall_a=f(a), wall_e=f(e), wall_n=f(n), wall_len2=f(len2),
        wall_top=f(city.wall_top_m), wall_mask=b(mask), wall_bldg=b(wb),
        bldg_top=f(city.bldg_height_m),
        bridge_c=f(0.5 * (b0 + b1)), bridge_t=f(t), bridge_n=f(nn), bridge_lo=f(blo),
        bridge_hi=f(bhi), bridge_mask=b(np.asarray(city.bridge_mask, bool)),
        ant_lo=f(alo), ant_hi=f(ahi), ant_mask=b(np.asarray(city.antenna_mask, bool)),
    )  # fmt: skip


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _slab(q0, dq, lo, hi, t_max):
    """Segment ``q0 + t dq``, ``0 < t < t_max``, meets the open boxes ``[lo, hi]`` (k, 3)."""
    small = jnp.abs(dq) < _TINY
    inv = 1.0 / jnp.where(small, 1.0, dq)
    t1 = (lo - q0) * inv
    t2 = (hi - q0) * inv
    inside = (q0 > lo) & (q0 < hi)
    tmin = jnp.where(small, jnp.where(inside, -jnp.inf, jnp.inf), jnp.minimum(t1, t2))
    tmax = jnp.where(small, jnp.where(inside, jnp.inf, -jnp.inf), jnp.maximum(t1, t2))
    enter = jnp.maximum(jnp.max(tmin, axis=-1), 0.0)
    leave = jnp.minimum(jnp.min(tmax, axis=-1), t_max)
    return enter < leave


def segment_blocked(scene: Scene, p0, d, t_max, exclude_wall=-1, roofs: bool = True):
    """True when ``p0 + t d`` (``p0, d (3,)``), ``0 < t < t_max`` (may be ``inf``), meets a
    building (walls, and roofs when ``roofs``), a sky bridge or an antenna; wall index
    ``exclude_wall`` is ignored (the reflecting wall). One segment: ``vmap`` for batches."""
    a, e, top = scene.wall_a, scene.wall_e, scene.wall_top
    d2 = d[:2]
    w = a - p0[:2]
    den = _cross(d2, e)
    ok = jnp.abs(den) > _TINY
    den_s = jnp.where(ok, den, 1.0)
    s = _cross(w, e) / den_s
    r = _cross(w, d2) / den_s
    z = p0[2] + s * d[2]
    idx = jnp.arange(a.shape[0])
    live = scene.wall_mask & (idx != exclude_wall)
    hit = ok & (s > 0) & (s < t_max) & (r >= 0) & (r <= 1) & (z >= 0) & (z < top) & live
    blocked = jnp.any(hit)
    if roofs:
        okz = jnp.abs(d[2]) > _TINY
        tr = (top - p0[2]) / jnp.where(okz, d[2], 1.0)
        q = p0[:2] + tr[:, None] * d2
        valid = okz & (tr > 0) & (tr < t_max)
        blocked |= _roof_hit(scene, q, valid)
    # sky bridges in their own frames
    dc = p0[:2] - scene.bridge_c
    q0 = jnp.stack(
        [jnp.sum(dc * scene.bridge_t, -1), jnp.sum(dc * scene.bridge_n, -1),
         jnp.broadcast_to(p0[2], dc.shape[:1])], -1)  # fmt: skip
    dq = jnp.stack(
        [scene.bridge_t @ d2, scene.bridge_n @ d2, jnp.broadcast_to(d[2], dc.shape[:1])], -1
    )
    blocked |= jnp.any(_slab(q0, dq, scene.bridge_lo, scene.bridge_hi, t_max) & scene.bridge_mask)
    hit_a = _slab(p0[None, :], d[None, :], scene.ant_lo, scene.ant_hi, t_max) & scene.ant_mask
    return blocked | jnp.any(hit_a)


def _roof_hit(scene: Scene, q, valid):
    """Per-wall query points ``q (nw, 2)`` at that wall's roof height (``valid (nw,)``): does
    any lie inside its building's footprint (crossing number, a ray towards +x_E)?"""
    a, e = scene.wall_a, scene.wall_e
    b = a + e
    straddle = (a[:, 0] > q[:, 0]) != (b[:, 0] > q[:, 0])
    den = jnp.where(straddle, e[:, 0], 1.0)
    x_e = a[:, 1] + (q[:, 0] - a[:, 0]) * e[:, 1] / den
    c = straddle & (x_e > q[:, 1]) & valid & scene.wall_mask
    nb = scene.bldg_top.shape[0]
    count = jax.ops.segment_sum(c.astype(jnp.int32), scene.wall_bldg, num_segments=nb + 1)
    return jnp.any(count[:nb] % 2 == 1)


def inside_building(scene: Scene, p):
    """True when ``p (3,)`` lies inside a building (below its roof), crossing number."""
    a, e = scene.wall_a, scene.wall_e
    b = a + e
    straddle = (a[:, 0] > p[0]) != (b[:, 0] > p[0])
    den = jnp.where(straddle, e[:, 0], 1.0)
    x_e = a[:, 1] + (p[0] - a[:, 0]) * e[:, 1] / den
    c = straddle & (x_e > p[1]) & (p[2] < scene.wall_top) & (p[2] >= 0) & scene.wall_mask
    nb = scene.bldg_top.shape[0]
    count = jax.ops.segment_sum(c.astype(jnp.int32), scene.wall_bldg, num_segments=nb + 1)
    return jnp.any(count[:nb] % 2 == 1)


def ray_clear(scene: Scene, p, u):
    """Line of sight from ``p (3,)`` along a climbing unit direction ``u (3,)`` (``u_h > 0``)
    to infinity, the receiver being outside every building (checked by :func:`visibility`)."""
    return ~segment_blocked(scene, p, u, jnp.inf, roofs=False)


class Reflection(NamedTuple):
    """The shortest single-bounce path: ``ok`` (bool), ``excess_m``, ``wall`` (int, -1 none),
    ``point_m (3,)`` the reflection point (meaningless when not ok)."""

    ok: jnp.ndarray
    excess_m: jnp.ndarray
    wall: jnp.ndarray
    point_m: jnp.ndarray


def reflection_candidates(scene: Scene, p, u):
    """Geometric specular candidates on every wall (module doc): ``(valid (nw,), excess_m
    (nw,), s_m (nw,) leg length, u_r (nw, 3) arrival direction, R (nw, 3) points)``."""
    n = scene.wall_n
    a = scene.wall_a
    dp = jnp.sum((p[:2] - a) * n, -1)
    un = n @ u[:2]
    same = dp * un > 0
    s = dp / jnp.where(same, un, 1.0)
    n3 = jnp.concatenate([n, jnp.zeros_like(n[:, :1])], -1)
    ur = u[None, :] - 2.0 * un[:, None] * n3
    R = p[None, :] + s[:, None] * ur
    r = jnp.sum((R[:, :2] - a) * scene.wall_e, -1) / jnp.where(
        scene.wall_len2 > 0, scene.wall_len2, 1.0
    )
    valid = same & (r >= 0) & (r <= 1) & (R[:, 2] >= 0) & (R[:, 2] <= scene.wall_top)
    valid &= scene.wall_mask
    excess = 2.0 * dp * un
    return valid, jnp.where(valid, excess, jnp.inf), s, ur, R


def reflect(scene: Scene, p, u, max_reflectors: int | None = 8) -> Reflection:
    """Shortest single-bounce reflection off a building wall reaching ``p (3,)`` from the
    satellite direction ``u (3,)`` (module doc); ``max_reflectors`` candidates are tested."""
    valid, excess, s, ur, R = reflection_candidates(scene, p, u)
    nw = valid.shape[0]
    k = nw if max_reflectors is None else min(int(max_reflectors), nw)
    neg, idx = jax.lax.top_k(-excess, k)
    cand = jnp.isfinite(neg)

    def legs(w):
        leg1 = segment_blocked(scene, p, ur[w], s[w], exclude_wall=w, roofs=True)
        leg2 = segment_blocked(scene, R[w], u, jnp.inf, exclude_wall=w, roofs=False)
        return ~(leg1 | leg2)

    ok = cand & jax.vmap(legs)(idx)
    first = jnp.argmax(ok)  # candidates are sorted by excess: the first clear one is shortest
    any_ok = jnp.any(ok)
    w = jnp.where(any_ok, idx[first], -1)
    return Reflection(
        ok=any_ok,
        excess_m=jnp.where(any_ok, -neg[first], 0.0),
        wall=w,
        point_m=R[idx[first]],
    )


class Visibility(NamedTuple):
    """Per satellite (``(..., ns)``): azimuth and elevation (rad) at the receiver, above the
    mask, line of sight, received through a reflection only (NLOS), its excess path (m, 0
    otherwise), received (LOS or NLOS by the option), and the receiver inside a building."""

    az_rad: jnp.ndarray
    el_rad: jnp.ndarray
    above_mask: jnp.ndarray
    los: jnp.ndarray
    nlos: jnp.ndarray
    excess_m: jnp.ndarray
    received: jnp.ndarray
    inside: jnp.ndarray  # (...,)


def check_options(nlos: str, mask_deg: float, max_reflectors):
    if nlos not in NLOS_OPTIONS:
        raise InputError(f"nlos must be one of {', '.join(NLOS_OPTIONS)}", field="nlos",
                         value=nlos)  # fmt: skip
    if not (np.isfinite(mask_deg) and 0.0 <= mask_deg < 90.0):
        raise InputError("elevation mask must be in [0, 90) deg", field="mask_deg",
                         value=mask_deg)  # fmt: skip
    if max_reflectors is not None and int(max_reflectors) < 1:
        raise InputError("max_reflectors must be >= 1 or None", field="max_reflectors",
                         value=max_reflectors)  # fmt: skip


def visibility(scene: Scene, pos, sat, *, mask_deg: float = 10.0, nlos: str = "exclude",
               max_reflectors: int | None = 8, healthy=None,
               max_nlos_sats: int | None = 12) -> Visibility:  # fmt: skip
    """Visibility of ``ns`` satellites at local positions ``sat (ns, 3)`` from ``pos (3,)``.

    ``nlos = "exclude"``: only line-of-sight satellites are received; ``"reflect"``: a blocked
    satellite whose reflection reaches the receiver is received with ``excess_m`` of extra
    range. ``nlos`` may also be a (traced) bool ``()``, True for ``"reflect"`` (the engine's
    traced option: one program for both; the reflection search then sits in a ``lax.cond``,
    done only where it is True when the flag is not batched); ``mask_deg`` may be traced.
    ``healthy (ns,)`` bool masks unusable satellites. The reflection search runs for
    at most ``max_nlos_sats`` blocked satellites above the mask, the highest first (static
    shapes; a lower one beyond that count counts as not received; ``None``: all). For batches use
    :func:`visibility_batch` (or ``vmap`` this).
    """
    # a traced flag or mask was checked where it was configured
    check_options(nlos if isinstance(nlos, str) else "exclude",
                  mask_deg if _concrete(mask_deg) else 10.0, max_reflectors)  # fmt: skip
    los_vec = sat - pos[None, :]
    rng = jnp.linalg.norm(los_vec, axis=-1)
    u = los_vec / rng[:, None]
    az, el = az_el(u)
    above = el > jnp.deg2rad(jnp.asarray(mask_deg, el.dtype))
    if healthy is not None:
        above &= jnp.asarray(healthy)
    inside = inside_building(scene, pos)
    los = jax.vmap(lambda uu: ray_clear(scene, pos, uu))(u) & above & ~inside

    def reflected():
        blocked = above & ~los & ~inside
        ns = u.shape[0]
        m = ns if max_nlos_sats is None else min(int(max_nlos_sats), ns)
        _, sel = jax.lax.top_k(jnp.where(blocked, el, -10.0), m)
        ref = jax.vmap(lambda uu: reflect(scene, pos, uu, max_reflectors))(u[sel])
        ok = ref.ok & blocked[sel]
        nl = jnp.zeros(ns, bool).at[sel].set(ok)
        excess = jnp.zeros_like(rng).at[sel].set(jnp.where(ok, ref.excess_m, 0.0))
        return nl, excess

    def direct_only():
        return jnp.zeros_like(los), jnp.zeros_like(rng)

    if isinstance(nlos, str):  # static choice
        nl, excess = reflected() if nlos == "reflect" else direct_only()
    else:  # traced: one program for both options
        nl, excess = jax.lax.cond(jnp.asarray(nlos, bool), reflected, direct_only)
    return Visibility(az, el, above, los, nl, excess, los | nl, inside)


def _concrete(x) -> bool:
    """Whether ``x`` is a set-up value (a Python or NumPy number) rather than an engine input
    (a JAX array, checked where it was configured)."""
    return isinstance(x, int | float | np.number)


def visibility_batch(scene: Scene, pos, sat, *, mask_deg: float = 10.0, nlos: str = "exclude",
                     max_reflectors: int | None = 8, healthy=None,
                     batch_size: int | None = None,
                     max_nlos_sats: int | None = 12) -> Visibility:  # fmt: skip
    """:func:`visibility` over positions ``pos (..., 3)`` with satellites ``sat (ns, 3)``
    shared or ``sat (..., ns, 3)`` per position (e.g. per run and epoch), jitted. ``batch_size``
    bounds memory (``lax.map`` in chunks of that many points)."""
    check_options(nlos, mask_deg, max_reflectors)
    return _visibility_batch(scene, jnp.asarray(pos), jnp.asarray(sat), healthy,
                             float(mask_deg), nlos, max_reflectors, batch_size,
                             max_nlos_sats)  # fmt: skip


@partial(jax.jit, static_argnums=(4, 5, 6, 7, 8))
def _visibility_batch(scene, pos, sat, healthy, mask_deg, nlos, max_reflectors, batch_size,
                      max_nlos_sats):  # fmt: skip
    pos = jnp.asarray(pos)
    sat = jnp.asarray(sat, pos.dtype)
    lead = pos.shape[:-1]
    ns = sat.shape[-2]
    P = pos.reshape(-1, 3)
    S = jnp.broadcast_to(sat, lead + (ns, 3)).reshape(-1, ns, 3)

    def one(args):
        p, s = args
        return visibility(scene, p, s, mask_deg=mask_deg, nlos=nlos,
                          max_reflectors=max_reflectors, healthy=healthy,
                          max_nlos_sats=max_nlos_sats)  # fmt: skip

    if batch_size is None:
        out = jax.vmap(lambda p, s: one((p, s)))(P, S)
    else:
        out = jax.lax.map(one, (P, S), batch_size=int(batch_size))
    return Visibility(*[x.reshape(lead + x.shape[1:]) for x in out])


#: the gnss receiver's static caps (:func:`receiver_visibility`; the sensor and the maps)
MAX_REFLECTORS = 8
MAX_NLOS_SATS = 12
#: the receiver's channels by default (the gnss sensor's ``max_sats`` default)
MAX_SATS = 12


def receiver_visibility(scene: Scene, pos, sat, healthy, *, mask_deg, nlos,
                        max_sats: int | None = MAX_SATS):  # fmt: skip
    """What the gnss receiver at ``pos (3,)`` receives of the satellites ``sat (ns, 3)``: the
    ONE definition the ``gnss`` sensor type and the maps of ``urbannav city gnss`` share.

    :func:`visibility` with the almanac's health ``healthy (ns,)`` bool (an unhealthy
    satellite is never received, whatever its geometry), the elevation mask ``mask_deg`` and
    the NLOS option ``nlos`` (``"exclude"``/``"reflect"`` or the engine's traced bool), the
    caps :data:`MAX_REFLECTORS` and :data:`MAX_NLOS_SATS`; then the receiver's ``max_sats``
    channels: of the received satellites the ``max_sats`` highest are used, the others count
    as not received (``None``: every satellite). Returns ``(vis, sel)``: the
    :class:`Visibility` of all ``ns`` satellites with ``received``, ``nlos`` and ``excess_m``
    restricted to the used channels, and ``sel (min(max_sats, ns),)`` the channel indices
    (received first, by elevation; a static shape for the sensor's measurement rows)."""
    if healthy is None:
        raise ValueError("receiver_visibility needs the almanac's health (ns,) bool")
    vis = visibility(scene, pos, sat, mask_deg=mask_deg, nlos=nlos,
                     max_reflectors=MAX_REFLECTORS, healthy=healthy,
                     max_nlos_sats=MAX_NLOS_SATS)  # fmt: skip
    ns = vis.el_rad.shape[-1]
    ms = ns if max_sats is None else min(int(max_sats), ns)
    score = jnp.where(vis.received, vis.el_rad, vis.el_rad - 10.0)
    _, sel = jax.lax.top_k(score, ms)
    chan = jnp.zeros(ns, bool).at[sel].set(True)
    vis = vis._replace(received=vis.received & chan, nlos=vis.nlos & chan,
                       excess_m=jnp.where(chan, vis.excess_m, 0.0))  # fmt: skip
    return vis, sel


def receiver_visibility_batch(scene: Scene, pos, sat, healthy, *, mask_deg: float = 10.0,
                              nlos: str = "exclude", max_sats: int | None = MAX_SATS,
                              batch_size: int | None = None) -> Visibility:  # fmt: skip
    """:func:`receiver_visibility` over positions ``pos (..., 3)`` with the satellites
    ``sat (ns, 3)`` and their health ``healthy (ns,)`` shared (the maps), jitted as ONE
    program (``lax.map`` in chunks of ``batch_size`` points)."""
    check_options(nlos, mask_deg, MAX_REFLECTORS)
    if healthy is None:
        raise ValueError("receiver_visibility_batch needs the almanac's health (ns,) bool")
    pos = jnp.asarray(pos)
    return _receiver_visibility_batch(scene, pos, jnp.asarray(sat, pos.dtype),
                                      jnp.asarray(healthy, bool), float(mask_deg), nlos,
                                      None if max_sats is None else int(max_sats),
                                      None if batch_size is None else int(batch_size))  # fmt: skip


@partial(jax.jit, static_argnums=(4, 5, 6, 7))
def _receiver_visibility_batch(scene, pos, sat, healthy, mask_deg, nlos, max_sats, batch_size):
    lead = pos.shape[:-1]
    P = pos.reshape(-1, 3)

    def one(p):
        return receiver_visibility(scene, p, sat, healthy, mask_deg=mask_deg, nlos=nlos,
                                   max_sats=max_sats)[0]  # fmt: skip

    out = jax.vmap(one)(P) if batch_size is None else jax.lax.map(one, P, batch_size=batch_size)
    return Visibility(*[x.reshape(lead + x.shape[1:]) for x in out])


def sky_mask_deg(scene: Scene, pos, az_deg, el_deg):
    """Blocking elevation per azimuth at ``pos (3,)``: for each ``az_deg (na,)`` the highest
    ``el_deg (ne,)`` whose ray is blocked (``-inf`` where none), for sky plots."""
    pos = jnp.asarray(pos)
    az = jnp.deg2rad(jnp.asarray(az_deg, pos.dtype))
    el = jnp.deg2rad(jnp.asarray(el_deg, pos.dtype))
    A, E = jnp.meshgrid(az, el, indexing="ij")
    u = jnp.stack([jnp.cos(E) * jnp.cos(A), jnp.cos(E) * jnp.sin(A), jnp.sin(E)], -1)
    clear = jax.vmap(jax.vmap(lambda uu: ray_clear(scene, pos, uu)))(u)
    return jnp.max(jnp.where(clear, -jnp.inf, jnp.asarray(el_deg, pos.dtype)[None, :]), axis=1)
