"""ALT and SL categories of a position (paper Sec. III.D, Figs. 8-9, Table 2).

For a position p = (x_N, x_E) at altitude h, the *current block set* B(p) is chosen in
this order (first non-empty wins):

1. the blocks whose rectangle contains p (flying over a block);
2. the blocks with a built side i whose frontage strip contains p: the strip in front of
   edge i, ``0 <= (p - c_i) . t_i <= len_i`` and ``0 < (p - c_i) . n_i <= reach`` (t the
   unit edge tangent, n the outward normal); these are the buildings lining the street p
   is on ("along a block", Fig. 9a, 9c);
3. the blocks within ``reach`` of p (distance to the rectangle): p is in a gap between
   frontages, i.e. an intersection, and these are "the buildings bordering the
   intersection" (Fig. 9b);
4. none: open space.

ALT (Fig. 8), with T = max and S = min of ``block_tallest_m`` / ``block_shortest_m``
over B(p):  ALT-1 if h > T;  ALT-3 if h < S;  ALT-2 otherwise (S <= h <= T).  An empty
B(p) has T = -inf, so open space is ALT-1.

SL (Fig. 9): SL-1 when the frontages containing p face each other (two strips whose
outward normals are within ~37 deg of opposite, i.e. buildings on both sides of the
street), SL-3 when they are on one side only, SL-2 in an intersection (case 3) and, by
the documented default, in open space (case 4). Over a block (case 1) SL-1.

Sky bridges and antennas do not change ALT or SL (the paper defines ALT by buildings);
they matter for :func:`urbannav.city.geometry.line_of_sight`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from urbannav.city.model import City

#: Reference directions for the "facing each other" test (half circle, 22.5 deg steps).
_N_DIRS = 8
#: cos of the largest angle between a strip normal and a reference direction.
_COS_FACING = 0.8

ALT_NAMES = {1: "ALT-1", 2: "ALT-2", 3: "ALT-3"}
SL_NAMES = {1: "SL-1", 2: "SL-2", 3: "SL-3"}


def _facing_table(city: City, dtype) -> jnp.ndarray:
    """(nk*4, 2*_N_DIRS) 0/1: strip normal faces +d_k (first half) or -d_k (second)."""
    ang = np.arange(_N_DIRS) * (np.pi / _N_DIRS)
    d = jnp.asarray(np.stack([np.cos(ang), np.sin(ang)], axis=-1), dtype)  # (8, 2)
    nrm = jnp.asarray(city.block_normal, dtype).reshape(-1, 2)
    proj = nrm @ d.T  # (nk*4, 8)
    return jnp.concatenate([proj > _COS_FACING, proj < -_COS_FACING], axis=-1).astype(dtype)


def block_context(city: City, pos):
    """Tallest and shortest building height around ``pos`` and the SL class.

    pos (..., 3) [x_N, x_E, h] -> (tallest (...,), shortest (...,), sl (...,) int32);
    tallest = -inf and shortest = +inf in open space (see module doc).
    """
    pos = jnp.asarray(pos)
    dtype = jnp.result_type(pos.dtype, jnp.float32)
    pos = pos.astype(dtype)
    p = pos[..., None, None, :2]  # (..., 1, 1, 2)
    c = jnp.asarray(city.block_corners, dtype)  # (nk, 4, 2)
    t = jnp.asarray(city.block_tangent, dtype)
    n = jnp.asarray(city.block_normal, dtype)
    length = jnp.asarray(city.block_edge_len_m, dtype)
    reach = jnp.asarray(city.block_reach_m, dtype)[:, None]
    valid = jnp.asarray(city.block_mask)
    sides = jnp.asarray(city.block_sides) & valid[:, None]

    d = p - c  # (..., nk, 4, 2)
    a = jnp.sum(d * t, axis=-1)  # along the edge
    b = jnp.sum(d * n, axis=-1)  # outward from the edge
    inside = jnp.all(b <= 0, axis=-1) & valid  # (..., nk)
    in_strip = (a >= 0) & (a <= length) & (b > 0) & (b <= reach) & sides  # (..., nk, 4)
    strip_blk = jnp.any(in_strip, axis=-1)
    # distance to the rectangle: outside -> nearest edge segment distance
    a_c = jnp.clip(a, 0, length)
    q = c + a_c[..., None] * t
    dist_edges = jnp.min(jnp.linalg.norm(p - q, axis=-1), axis=-1)
    near = (dist_edges <= reach[:, 0]) & valid & ~inside

    any_inside = jnp.any(inside, axis=-1, keepdims=True)
    any_strip = jnp.any(strip_blk, axis=-1, keepdims=True)
    sel = jnp.where(any_inside, inside, jnp.where(any_strip, strip_blk, near))
    tall = jnp.asarray(city.block_tallest_m, dtype)
    short = jnp.asarray(city.block_shortest_m, dtype)
    tallest = jnp.max(jnp.where(sel, tall, -jnp.inf), axis=-1)
    shortest = jnp.min(jnp.where(sel, short, jnp.inf), axis=-1)

    strips = in_strip.reshape(in_strip.shape[:-2] + (-1,)).astype(dtype)  # (..., nk*4)
    occ = strips @ _facing_table(city, dtype)  # (..., 16)
    facing = jnp.any((occ[..., :_N_DIRS] > 0) & (occ[..., _N_DIRS:] > 0), axis=-1)
    sl = jnp.where(
        any_inside[..., 0],
        1,
        jnp.where(any_strip[..., 0], jnp.where(facing, 1, 3), 2),
    ).astype(jnp.int32)
    return tallest, shortest, sl


def alt_class(h, tallest, shortest):
    """ALT category (Fig. 8): 1 if h > tallest, 3 if h < shortest, else 2 (int32)."""
    return jnp.where(h > tallest, 1, jnp.where(h < shortest, 3, 2)).astype(jnp.int32)


def classify(city: City, pos):
    """ALT and SL categories at positions ``pos (..., 3)`` [x_N, x_E, h] (Sec. III.D).

    Returns ``(alt, sl)``, int32 arrays of shape ``(...)`` with values in {1, 2, 3}.
    Pure JAX, static shapes: jit- and vmap-able, any batch shape.
    """
    pos = jnp.asarray(pos)
    tallest, shortest, sl = block_context(city, pos)
    h = pos[..., 2].astype(tallest.dtype)
    return alt_class(h, tallest, shortest), sl
