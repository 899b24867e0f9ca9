"""Geometry queries against a :class:`~urbannav.city.model.City` (vectorised JAX).

2D vectors are (x_N, x_E); the heading psi is measured from north towards east, so the
aircraft moves along (cos psi, sin psi) and a camera looking to the right
(``side = +1``) or left (``side = -1``) looks along (cos(psi + side pi/2),
sin(psi + side pi/2)).
"""

from __future__ import annotations

import jax.numpy as jnp

from urbannav.city.model import City
from urbannav.errors import InputError


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _walls(city: City, dtype):
    a = jnp.asarray(city.wall_p0, dtype)
    e = jnp.asarray(city.wall_p1, dtype) - a
    top = jnp.asarray(city.wall_top_m, dtype)
    return a, e, top, jnp.asarray(city.wall_mask)


def _dtype(*xs):
    return jnp.result_type(*[jnp.asarray(x).dtype for x in xs], jnp.float32)


def wall_hit(city: City, pos, psi, side, max_range_m=jnp.inf):
    """First wall hit by the side-looking camera ray.

    pos (..., 3), psi (...) -> (L (...), range (...)): ``L`` is the perpendicular distance
    from the point to the plane of the wall that the ray meets first (the paper's L in
    Eq. 5), ``range`` the distance along the ray. Only walls whose roof is at or above the
    aircraft's altitude are seen (``0 <= h <= top``). Both are ``inf`` when no wall is met
    within ``max_range_m`` along the ray.
    """
    if isinstance(side, int | float) and side not in (-1, 1):
        raise InputError("side must be -1 (left) or +1 (right)", field="side", value=side)
    dtype = _dtype(pos, psi)
    pos = jnp.asarray(pos, dtype)
    psi = jnp.asarray(psi, dtype)
    look = psi + side * (jnp.pi / 2)
    u = jnp.stack([jnp.cos(look), jnp.sin(look)], axis=-1)[..., None, :]  # (..., 1, 2)
    p = pos[..., None, :2]
    h = pos[..., None, 2]
    a, e, top, mask = _walls(city, dtype)
    w = a - p  # (..., nw, 2)
    den = _cross(u, e)
    ok_den = jnp.abs(den) > 1e-12
    den_s = jnp.where(ok_den, den, 1.0)
    s = _cross(w, e) / den_s  # along the ray
    r = _cross(w, u) / den_s  # along the wall
    hit = ok_den & (s > 0) & (r >= 0) & (r <= 1) & (h <= top) & (h >= 0) & mask
    hit = hit & (s <= jnp.asarray(max_range_m, dtype))
    s_hit = jnp.where(hit, s, jnp.inf)
    k = jnp.argmin(s_hit, axis=-1)
    rng = jnp.min(s_hit, axis=-1)
    e_k = e[k]
    w_k = jnp.take_along_axis(w, k[..., None, None], axis=-2)[..., 0, :]
    elen = jnp.linalg.norm(e_k, axis=-1)
    perp = jnp.abs(_cross(e_k, w_k)) / jnp.where(elen > 0, elen, 1.0)
    L = jnp.where(jnp.isfinite(rng), perp, jnp.inf)
    return L, rng


def wall_distance(city: City, pos, psi, side, max_range_m=jnp.inf):
    """The paper's L (Eq. 5): perpendicular distance to the wall seen looking ``side``.

    pos (..., 3) [x_N, x_E, h], psi (...) rad, side -1 (left) / +1 (right) -> L (...) m,
    ``inf`` when no wall is seen within ``max_range_m`` (see :func:`wall_hit`).
    """
    return wall_hit(city, pos, psi, side, max_range_m)[0]


def inside_building(city: City, pos):
    """True where ``pos (..., 3)`` lies inside a building (below its roof).

    Crossing-number test with a ray towards +x_E, counting the walls taller than h;
    buildings are assumed not to overlap.
    """
    dtype = _dtype(pos)
    pos = jnp.asarray(pos, dtype)
    p = pos[..., None, :2]
    h = pos[..., None, 2]
    a, e, top, mask = _walls(city, dtype)
    b = a + e
    straddle = (a[..., 0] > p[..., 0]) != (b[..., 0] > p[..., 0])
    den = jnp.where(straddle, e[..., 0], 1.0)
    x_e = a[..., 1] + (p[..., 0] - a[..., 0]) * e[..., 1] / den
    cross = straddle & (x_e > p[..., 1]) & (h < top) & (h >= 0) & mask
    return (jnp.sum(cross, axis=-1) % 2) == 1


def _segment_hits_boxes(q0, dq, lo, hi):
    """Slab test: segment q0 + s dq, s in [0, 1], against boxes [lo, hi] (last axis 3)."""
    small = jnp.abs(dq) < 1e-12
    inv = 1.0 / jnp.where(small, 1.0, dq)
    t1 = (lo - q0) * inv
    t2 = (hi - q0) * inv
    inside_slab = (q0 >= lo) & (q0 <= hi)
    tmin = jnp.where(small, jnp.where(inside_slab, -jnp.inf, jnp.inf), jnp.minimum(t1, t2))
    tmax = jnp.where(small, jnp.where(inside_slab, jnp.inf, -jnp.inf), jnp.maximum(t1, t2))
    enter = jnp.maximum(jnp.max(tmin, axis=-1), 0.0)
    leave = jnp.minimum(jnp.min(tmax, axis=-1), 1.0)
    return enter <= leave


def _bridges_blocked(city: City, p0, p1, dtype):
    b0 = jnp.asarray(city.bridge_p0, dtype)
    b1 = jnp.asarray(city.bridge_p1, dtype)
    axis = b1 - b0
    blen = jnp.linalg.norm(axis, axis=-1)
    t = axis / jnp.where(blen > 0, blen, 1.0)[:, None]
    n = jnp.stack([-t[:, 1], t[:, 0]], axis=-1)
    mid = 0.5 * (b0 + b1)

    def local(p):
        d = p[..., None, :2] - mid
        return jnp.stack(
            [
                jnp.sum(d * t, -1),
                jnp.sum(d * n, -1),
                jnp.broadcast_to(p[..., None, 2], d.shape[:-1]),
            ],
            -1,
        )

    q0, q1 = local(p0), local(p1)
    half_w = 0.5 * jnp.asarray(city.bridge_width_m, dtype)
    lo = jnp.stack([-0.5 * blen, -half_w, jnp.asarray(city.bridge_bottom_m, dtype)], -1)
    hi = jnp.stack([0.5 * blen, half_w, jnp.asarray(city.bridge_top_m, dtype)], -1)
    hit = _segment_hits_boxes(q0, q1 - q0, lo, hi) & jnp.asarray(city.bridge_mask)
    return jnp.any(hit, axis=-1)


def _antennas_blocked(city: City, p0, p1, dtype):
    xy = jnp.asarray(city.antenna_xy, dtype)
    r = jnp.asarray(city.antenna_radius_m, dtype)[:, None]
    lo = jnp.concatenate([xy - r, jnp.asarray(city.antenna_base_m, dtype)[:, None]], -1)
    hi = jnp.concatenate([xy + r, jnp.asarray(city.antenna_top_m, dtype)[:, None]], -1)
    hit = _segment_hits_boxes(p0[..., None, :], (p1 - p0)[..., None, :], lo, hi)
    return jnp.any(hit & jnp.asarray(city.antenna_mask), axis=-1)


def _walls_blocked(city: City, p0, p1, dtype):
    a, e, top, mask = _walls(city, dtype)
    u = (p1 - p0)[..., None, :2]
    w = a - p0[..., None, :2]
    den = _cross(u, e)
    ok_den = jnp.abs(den) > 1e-12
    den_s = jnp.where(ok_den, den, 1.0)
    s = _cross(w, e) / den_s
    r = _cross(w, u) / den_s
    z = p0[..., None, 2] + s * (p1 - p0)[..., None, 2]
    hit = ok_den & (s >= 0) & (s <= 1) & (r >= 0) & (r <= 1) & (z < top) & (z >= 0) & mask
    return jnp.any(hit, axis=-1)


def line_of_sight(city: City, p0, p1):
    """True where the segment p0 -> p1 (each (..., 3)) is clear of every obstacle.

    Blocked by a building when it crosses a wall below the roof (2D segment crossing with
    the segment's height at the crossing below ``wall_top_m``) or starts/ends inside one;
    blocked by a sky bridge (oriented box) or an antenna (square mast) by slab tests.
    """
    dtype = _dtype(p0, p1)
    p0 = jnp.asarray(p0, dtype)
    p1 = jnp.asarray(p1, dtype)
    p0, p1 = jnp.broadcast_arrays(p0, p1)
    blocked = _walls_blocked(city, p0, p1, dtype)
    blocked |= inside_building(city, p0) | inside_building(city, p1)
    blocked |= _bridges_blocked(city, p0, p1, dtype)
    blocked |= _antennas_blocked(city, p0, p1, dtype)
    return ~blocked
