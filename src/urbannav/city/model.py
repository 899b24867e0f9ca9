"""The city as arrays: the paper's map knowledge (Sec. III.B) in local metres.

Frame: 2D points are ``(x_N, x_E)`` (north, east), heights ``h`` are up, in metres.

A :class:`City` is a NamedTuple pytree of NumPy arrays built once at set-up
(:func:`make_city`); the JAX queries (:mod:`urbannav.city.classify`,
:mod:`urbannav.city.geometry`) cast them to the dtype of the query points. Every
group is padded to at least one entry and carries a boolean ``*_mask``; padded
entries never block, never count and are never seen, so cities can also be padded
to common shapes (:func:`pad_city`) and share one compiled loop.

Groups and shapes (``nb`` buildings, ``V`` vertices, ``nw`` walls, ``nk`` blocks,
``ns`` streets, ``ni`` intersections, ``nr`` sky bridges, ``na`` antennas):

- buildings: extruded polygons (boxes are 4-vertex polygons), ``bldg_vertices
  (nb, V, 2)`` padded by repeating the last vertex, ``bldg_nvert (nb,)``,
  ``bldg_height_m (nb,)`` roof height above ground, ``bldg_block (nb,)`` owning block
  or -1.
- walls: every footprint edge as a vertical wall from the ground to the roof,
  ``wall_p0, wall_p1 (nw, 2)``, ``wall_top_m (nw,)``, ``wall_bldg (nw,)``.
- blocks: the paper's "four corners of each block along with the heights of the
  tallest and shortest buildings" (Sec. III.B). A block is a row of buildings
  bounded by streets, as an oriented rectangle ``block_corners (nk, 4, 2)``
  (counter-clockwise in the (x_E, x_N) map, i.e. as drawn on a map), with
  ``block_tallest_m``, ``block_shortest_m``, ``block_sides (nk, 4)`` (edge ``i``
  from corner ``i`` to ``i+1`` has buildings along it and so forms a street wall),
  ``block_reach_m (nk,)`` (how far into the street in front of a side the block
  counts as "the current block"), and derived per-edge ``block_tangent``,
  ``block_normal`` (outward) ``(nk, 4, 2)``, ``block_edge_len_m (nk, 4)``.
- streets: centre lines ``street_p0, street_p1 (ns, 2)``, ``street_width_m``.
- intersections: ``inter_corners (ni, 4, 2)`` (drawing and counting; the
  classification finds intersections from the blocks, see ``classify``).
- sky bridges: a box spanning a street, axis ``bridge_p0 -> bridge_p1 (nr, 2)``
  (wall to wall), ``bridge_width_m`` across the axis, between ``bridge_bottom_m``
  and ``bridge_top_m``.
- antennas: thin square masts, ``antenna_xy (na, 2)``, ``antenna_base_m``,
  ``antenna_top_m``, ``antenna_radius_m`` (half side).
- ``origin_lonlat (2,)``: longitude/latitude of the local origin of loaded data
  (NaN for generated cities).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from urbannav.errors import InputError


class City(NamedTuple):
    """Buildings, blocks, streets, intersections, sky bridges, antennas (see module doc)."""

    bldg_vertices: np.ndarray
    bldg_nvert: np.ndarray
    bldg_height_m: np.ndarray
    bldg_block: np.ndarray
    bldg_mask: np.ndarray
    wall_p0: np.ndarray
    wall_p1: np.ndarray
    wall_top_m: np.ndarray
    wall_bldg: np.ndarray
    wall_mask: np.ndarray
    block_corners: np.ndarray
    block_tallest_m: np.ndarray
    block_shortest_m: np.ndarray
    block_sides: np.ndarray
    block_reach_m: np.ndarray
    block_tangent: np.ndarray
    block_normal: np.ndarray
    block_edge_len_m: np.ndarray
    block_mask: np.ndarray
    street_p0: np.ndarray
    street_p1: np.ndarray
    street_width_m: np.ndarray
    street_mask: np.ndarray
    inter_corners: np.ndarray
    inter_mask: np.ndarray
    bridge_p0: np.ndarray
    bridge_p1: np.ndarray
    bridge_width_m: np.ndarray
    bridge_bottom_m: np.ndarray
    bridge_top_m: np.ndarray
    bridge_mask: np.ndarray
    antenna_xy: np.ndarray
    antenna_base_m: np.ndarray
    antenna_top_m: np.ndarray
    antenna_radius_m: np.ndarray
    antenna_mask: np.ndarray
    origin_lonlat: np.ndarray

    @property
    def n_buildings(self) -> int:
        return int(np.sum(self.bldg_mask))

    @property
    def n_blocks(self) -> int:
        return int(np.sum(self.block_mask))

    @property
    def n_sky_bridges(self) -> int:
        return int(np.sum(self.bridge_mask))

    @property
    def n_antennas(self) -> int:
        return int(np.sum(self.antenna_mask))

    def buildings(self) -> list[tuple[np.ndarray, float]]:
        """Footprints ``(V_i, 2)`` and heights of the real (unpadded) buildings."""
        out = []
        for i in np.flatnonzero(self.bldg_mask):
            out.append((self.bldg_vertices[i, : self.bldg_nvert[i]], float(self.bldg_height_m[i])))
        return out


class Building(NamedTuple):
    """Set-up description of one building: footprint ``(V, 2)`` [x_N, x_E], roof height."""

    footprint: np.ndarray
    height_m: float
    block: int = -1


class Block(NamedTuple):
    """Set-up description of a block: 4 corners (any winding), sides with buildings, reach."""

    corners: np.ndarray
    sides: tuple[bool, bool, bool, bool] = (True, True, True, True)
    reach_m: float = 30.0


class SkyBridge(NamedTuple):
    p0: tuple[float, float]
    p1: tuple[float, float]
    width_m: float
    bottom_m: float
    top_m: float


class Antenna(NamedTuple):
    xy: tuple[float, float]
    base_m: float
    top_m: float
    radius_m: float = 0.3


def box(n0: float, n1: float, e0: float, e1: float) -> np.ndarray:
    """Axis-aligned rectangle ``[n0, n1] x [e0, e1]`` as 4 corners ``(4, 2)`` [x_N, x_E]."""
    return np.array([[n0, e0], [n0, e1], [n1, e1], [n1, e0]], dtype=float)


def _is_ccw(corners: np.ndarray) -> bool:
    """True when a polygon ``(V, 2)`` [x_N, x_E] runs counter-clockwise on the map (x_E right, x_N up)."""
    c = np.asarray(corners, dtype=float)
    e, n = c[:, 1], c[:, 0]
    return bool(np.sum(e * np.roll(n, -1) - np.roll(e, -1) * n) >= 0)


def _ccw(corners: np.ndarray) -> np.ndarray:
    """Order a convex quad counter-clockwise on the map."""
    c = np.asarray(corners, dtype=float)
    return c.copy() if _is_ccw(c) else c[::-1].copy()


def _edge_frames(corners: np.ndarray):
    """Unit tangents, outward normals and lengths of each edge of ``(k, 4, 2)`` quads."""
    d = np.roll(corners, -1, axis=1) - corners
    length = np.linalg.norm(d, axis=-1)
    t = d / np.maximum(length, 1e-12)[..., None]
    centre = corners.mean(axis=1, keepdims=True)
    n = np.stack([-t[..., 1], t[..., 0]], axis=-1)
    mid = corners + 0.5 * d
    flip = np.sum((mid - centre) * n, axis=-1) < 0
    n = np.where(flip[..., None], -n, n)
    return t, n, length


def _pad(a: np.ndarray, n: int, fill) -> np.ndarray:
    if a.shape[0] >= n:
        return a
    pad = np.full((n - a.shape[0],) + a.shape[1:], fill, dtype=a.dtype)
    return np.concatenate([a, pad], axis=0)


def make_city(
    buildings: Sequence[Building],
    blocks: Sequence[Block] = (),
    *,
    streets: Sequence[tuple[tuple[float, float], tuple[float, float], float]] = (),
    intersections: Sequence[np.ndarray] = (),
    sky_bridges: Sequence[SkyBridge] = (),
    antennas: Sequence[Antenna] = (),
    origin_lonlat: tuple[float, float] = (np.nan, np.nan),
) -> City:
    """Assemble a :class:`City` from set-up descriptions (NumPy, not jitted).

    Buildings with ``block = -1`` are assigned to the block whose rectangle contains
    their footprint centroid (if any). ``block_tallest_m`` / ``block_shortest_m`` are the
    max / min roof heights of each block's buildings (Sec. III.B); blocks without
    buildings are dropped (a park is the absence of a block).
    """
    for i, b in enumerate(buildings):
        fp = np.asarray(b.footprint, dtype=float)
        if fp.ndim != 2 or fp.shape[1] != 2 or fp.shape[0] < 3:
            raise InputError(
                "a building footprint needs >= 3 [x_N, x_E] vertices",
                field=f"buildings[{i}]",
                value=fp.shape,
            )
        if not np.all(np.isfinite(fp)) or not np.isfinite(b.height_m) or b.height_m <= 0:
            raise InputError(
                "building height must be finite and > 0",
                field=f"buildings[{i}].height_m",
                value=b.height_m,
            )
    corners = np.array([_ccw(np.asarray(k.corners, dtype=float)) for k in blocks]).reshape(-1, 4, 2)
    # CCW reversal reverses the edge order: keep sides attached to the same edges.
    sides = []
    for k in blocks:
        s = np.asarray(k.sides, dtype=bool)
        if s.shape != (4,):
            raise InputError("block sides need 4 flags", field="blocks.sides", value=k.sides)
        if not _is_ccw(k.corners):  # reversed: edge i (c_i -> c_i+1) becomes edge 2 - i (mod 4)
            s = s[[2, 1, 0, 3]]
        sides.append(s)
    sides_a = np.array(sides, dtype=bool).reshape(-1, 4)
    reach = np.array([k.reach_m for k in blocks], dtype=float)
    if np.any(reach <= 0):
        raise InputError("block reach must be > 0 m", field="blocks.reach_m", value=reach.min())

    # assign buildings to blocks
    t, n, length = _edge_frames(corners) if len(corners) else (None, None, None)
    assign = []
    for b in buildings:
        blk = int(b.block)
        if blk < 0 and len(corners):
            c = np.asarray(b.footprint, dtype=float).mean(axis=0)
            inside = np.all(np.sum((c[None, None] - corners) * n, axis=-1) <= 1e-6, axis=-1)
            hits = np.flatnonzero(inside)
            blk = int(hits[0]) if hits.size else -1
        assign.append(blk)
    assign_a = np.array(assign, dtype=np.int32)
    heights = np.array([b.height_m for b in buildings], dtype=float)
    keep = [k for k in range(len(blocks)) if np.any(assign_a == k)]
    remap = {old: new for new, old in enumerate(keep)}
    assign_a = np.array([remap.get(int(a), -1) for a in assign_a], dtype=np.int32)
    corners, sides_a, reach = corners[keep], sides_a[keep], reach[keep]
    tallest = np.array([heights[assign_a == k].max() for k in range(len(keep))], dtype=float)
    shortest = np.array([heights[assign_a == k].min() for k in range(len(keep))], dtype=float)

    nb = max(len(buildings), 1)
    vmax = max([len(b.footprint) for b in buildings], default=4)
    verts = np.zeros((nb, vmax, 2))
    nvert = np.zeros(nb, dtype=np.int32)
    walls_p0, walls_p1, walls_top, walls_b = [], [], [], []
    for i, b in enumerate(buildings):
        fp = np.asarray(b.footprint, dtype=float)
        if np.allclose(fp[0], fp[-1]):
            fp = fp[:-1]
        verts[i, : len(fp)] = fp
        verts[i, len(fp) :] = fp[-1]
        nvert[i] = len(fp)
        walls_p0.append(fp)
        walls_p1.append(np.roll(fp, -1, axis=0))
        walls_top.append(np.full(len(fp), b.height_m))
        walls_b.append(np.full(len(fp), i, dtype=np.int32))
    nbld = len(buildings)
    wp0 = np.concatenate(walls_p0) if walls_p0 else np.zeros((0, 2))
    wp1 = np.concatenate(walls_p1) if walls_p1 else np.zeros((0, 2))
    wtop = np.concatenate(walls_top) if walls_top else np.zeros(0)
    wb = np.concatenate(walls_b) if walls_b else np.zeros(0, dtype=np.int32)
    nw = max(len(wp0), 1)

    nk = max(len(keep), 1)
    if len(keep):
        t, n, length = _edge_frames(corners)
    else:
        corners = np.zeros((0, 4, 2))
        t = n = np.zeros((0, 4, 2))
        length = np.zeros((0, 4))

    st_p0 = np.array([s[0] for s in streets], dtype=float).reshape(-1, 2)
    st_p1 = np.array([s[1] for s in streets], dtype=float).reshape(-1, 2)
    st_w = np.array([s[2] for s in streets], dtype=float)
    ic = np.array([_ccw(np.asarray(q, dtype=float)) for q in intersections]).reshape(-1, 4, 2)
    br = list(sky_bridges)
    for r in br:
        if not (r.top_m > r.bottom_m >= 0 and r.width_m > 0):
            raise InputError(
                "sky bridge needs top_m > bottom_m >= 0 and width_m > 0",
                field="sky_bridges",
                value=r,
            )
    an = list(antennas)
    for a in an:
        if not (a.top_m > a.base_m >= 0 and a.radius_m > 0):
            raise InputError(
                "antenna needs top_m > base_m >= 0 and radius_m > 0", field="antennas", value=a
            )

    return City(
        bldg_vertices=verts,
        bldg_nvert=nvert,
        bldg_height_m=_pad(heights, nb, 0.0),
        bldg_block=_pad(assign_a, nb, -1),
        bldg_mask=_pad(np.ones(nbld, bool), nb, False),
        wall_p0=_pad(wp0, nw, 0.0),
        wall_p1=_pad(wp1, nw, 0.0),
        wall_top_m=_pad(wtop, nw, 0.0),
        wall_bldg=_pad(wb, nw, -1),
        wall_mask=_pad(np.ones(len(wp0), bool), nw, False),
        block_corners=_pad(corners, nk, 0.0),
        block_tallest_m=_pad(tallest, nk, 0.0),
        block_shortest_m=_pad(shortest, nk, 0.0),
        block_sides=_pad(sides_a, nk, False),
        block_reach_m=_pad(reach, nk, 1.0),
        block_tangent=_pad(t, nk, 0.0),
        block_normal=_pad(n, nk, 0.0),
        block_edge_len_m=_pad(length, nk, 0.0),
        block_mask=_pad(np.ones(len(keep), bool), nk, False),
        street_p0=_pad(st_p0, 1, 0.0),
        street_p1=_pad(st_p1, 1, 0.0),
        street_width_m=_pad(st_w, 1, 0.0),
        street_mask=_pad(np.ones(len(st_w), bool), 1, False),
        inter_corners=_pad(ic, 1, 0.0),
        inter_mask=_pad(np.ones(len(ic), bool), 1, False),
        bridge_p0=_pad(np.array([r.p0 for r in br], float).reshape(-1, 2), 1, 0.0),
        bridge_p1=_pad(np.array([r.p1 for r in br], float).reshape(-1, 2), 1, 0.0),
        bridge_width_m=_pad(np.array([r.width_m for r in br], float), 1, 0.0),
        bridge_bottom_m=_pad(np.array([r.bottom_m for r in br], float), 1, 0.0),
        bridge_top_m=_pad(np.array([r.top_m for r in br], float), 1, 0.0),
        bridge_mask=_pad(np.ones(len(br), bool), 1, False),
        antenna_xy=_pad(np.array([a.xy for a in an], float).reshape(-1, 2), 1, 0.0),
        antenna_base_m=_pad(np.array([a.base_m for a in an], float), 1, 0.0),
        antenna_top_m=_pad(np.array([a.top_m for a in an], float), 1, 0.0),
        antenna_radius_m=_pad(np.array([a.radius_m for a in an], float), 1, 0.0),
        antenna_mask=_pad(np.ones(len(an), bool), 1, False),
        origin_lonlat=np.asarray(origin_lonlat, dtype=float),
    )


def translate(city: City, d_n_m: float, d_e_m: float) -> City:
    """The same city shifted by ``(d_n_m, d_e_m)`` (a pure function of arrays)."""
    d = np.array([d_n_m, d_e_m], dtype=float)
    return city._replace(
        bldg_vertices=city.bldg_vertices + d,
        wall_p0=city.wall_p0 + d,
        wall_p1=city.wall_p1 + d,
        block_corners=city.block_corners + d,
        street_p0=city.street_p0 + d,
        street_p1=city.street_p1 + d,
        inter_corners=city.inter_corners + d,
        bridge_p0=city.bridge_p0 + d,
        bridge_p1=city.bridge_p1 + d,
        antenna_xy=city.antenna_xy + d,
    )


def rotate(city: City, angle_rad: float, centre: tuple[float, float] = (0.0, 0.0)) -> City:
    """The city turned by ``angle_rad`` about ``centre`` (positive from north towards east)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    rot = np.array([[c, -s], [s, c]])  # (x_N, x_E) -> rotated; north (1, 0) goes to (c, s)
    o = np.asarray(centre, dtype=float)

    def r(a):
        return (np.asarray(a, dtype=float) - o) @ rot.T + o

    corners = r(city.block_corners)
    t, n, length = _edge_frames(corners)
    return city._replace(
        bldg_vertices=r(city.bldg_vertices),
        wall_p0=r(city.wall_p0),
        wall_p1=r(city.wall_p1),
        block_corners=corners,
        block_tangent=t,
        block_normal=n,
        block_edge_len_m=length,
        street_p0=r(city.street_p0),
        street_p1=r(city.street_p1),
        inter_corners=r(city.inter_corners),
        bridge_p0=r(city.bridge_p0),
        bridge_p1=r(city.bridge_p1),
        antenna_xy=r(city.antenna_xy),
    )


def mirror_east_west(city: City) -> City:
    """The city reflected through the plane x_E = 0 (x_E -> -x_E)."""

    def m(a):
        a = np.array(a, dtype=float, copy=True)
        a[..., 1] = -a[..., 1]
        return a

    corners = m(city.block_corners)[:, ::-1]  # reflection flips winding: restore CCW
    sides = city.block_sides[:, [2, 1, 0, 3]]
    t, n, length = _edge_frames(corners)
    return city._replace(
        bldg_vertices=m(city.bldg_vertices),
        wall_p0=m(city.wall_p0),
        wall_p1=m(city.wall_p1),
        block_corners=corners,
        block_sides=sides,
        block_tangent=t,
        block_normal=n,
        block_edge_len_m=length,
        street_p0=m(city.street_p0),
        street_p1=m(city.street_p1),
        inter_corners=m(city.inter_corners)[:, ::-1],
        bridge_p0=m(city.bridge_p0),
        bridge_p1=m(city.bridge_p1),
        antenna_xy=m(city.antenna_xy),
    )


def pad_city(city: City, **sizes: int) -> City:
    """Pad groups to at least the given sizes (``buildings=, walls=, blocks=, bridges=,
    antennas=``) with masked entries, so that several cities share array shapes."""
    groups = {
        "buildings": ("bldg_", {"bldg_block": -1}),
        "walls": ("wall_", {"wall_bldg": -1}),
        "blocks": ("block_", {"block_reach_m": 1.0}),
        "bridges": ("bridge_", {}),
        "antennas": ("antenna_", {}),
    }
    out = city._asdict()
    for key, size in sizes.items():
        if key not in groups:
            raise InputError(
                f"unknown group {key!r} (known: {', '.join(groups)})", field="pad_city", value=key
            )
        prefix, fills = groups[key]
        for name in out:
            if name.startswith(prefix):
                fill = fills.get(name, False if out[name].dtype == bool else 0)
                out[name] = _pad(out[name], size, fill)
    return City(**out)
