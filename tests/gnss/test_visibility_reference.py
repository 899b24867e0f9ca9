"""Line of sight and reflections against an independent brute-force NumPy ray-prism reference
on random cities (convex and concave footprints, either winding, sky bridges, antennas).

The reference clips the ray against each prism as a whole: the parameter intervals where
the ray's plan-view line is inside the footprint polygon (sorted edge crossings), then
whether the height along the ray is within (0, H) on any of them; boxes (bridges, masts) by
Cyrus-Beck clipping against their six faces; reflections by the image of the receiver in
the wall plane. No code is shared with urbannav.gnss.visibility."""

import math
from functools import partial

import jax
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from urbannav.city.model import Antenna, Building, SkyBridge, make_city, pad_city
from urbannav.gnss import visibility as vis

EPS = 1e-7

# module-level jitted kernels: padded cities share shapes, so each compiles once
_los = jax.jit(jax.vmap(vis.ray_clear, in_axes=(None, 0, 0)))
_seg = jax.jit(jax.vmap(partial(vis.segment_blocked, roofs=True), in_axes=(None, 0, 0, 0, 0)))
_seg_nr = jax.jit(jax.vmap(partial(vis.segment_blocked, roofs=False), in_axes=(None, 0, 0, 0, 0)))
_refl = jax.jit(jax.vmap(partial(vis.reflect, max_reflectors=None), in_axes=(None, 0, 0)))
_inside = jax.jit(jax.vmap(vis.inside_building, in_axes=(None, 0)))


# ------------------------------------------------------------------ random cities
def random_city(seed):
    rng = np.random.default_rng(seed)
    cell, street = 30.0, 12.0
    blds, polys = [], []
    for i in range(4):
        for j in range(4):
            if rng.random() < 0.15:
                continue
            n0, e0 = i * (cell + street), j * (cell + street)
            kind = rng.integers(3)
            if kind == 0:
                a, b = np.sort(rng.uniform(0, cell, 2)), np.sort(rng.uniform(0, cell, 2))
                a[1], b[1] = max(a[1], a[0] + 5), max(b[1], b[0] + 5)
                fp = np.array([[a[0], b[0]], [a[0], b[1]], [a[1], b[1]], [a[1], b[0]]])
            elif kind == 1:  # L shape (concave)
                c, d = rng.uniform(8, 22, 2)
                fp = np.array([[0, 0], [0, cell], [c, cell], [c, d], [cell, d], [cell, 0]])
            else:  # rotated convex polygon on an ellipse
                k = rng.integers(5, 8)
                ang = np.sort(rng.uniform(0, 2 * np.pi, k))
                rot = rng.uniform(0, np.pi)
                x, y = 12 * np.cos(ang), 7 * np.sin(ang)
                fp = 15 + np.stack([x * np.cos(rot) - y * np.sin(rot),
                                    x * np.sin(rot) + y * np.cos(rot)], -1)  # fmt: skip
            fp = fp + [n0, e0]
            if rng.random() < 0.5:
                fp = fp[::-1]
            if Polygon(fp).area < 20 or not Polygon(fp).is_valid:
                continue
            h = float(rng.uniform(8, 60))
            blds.append(Building(fp.astype(float), h))
            polys.append((Polygon(fp), h))
    bridges = [
        SkyBridge((35.0, 10.0), (35.0, 50.0), 4.0, 15.0, 19.0),
        SkyBridge((60.0, 77.0), (100.0, 77.0), 3.0, 25.0, 28.0),
    ]
    ants = [Antenna((15.0, 15.0), 20.0, 75.0, 0.8), Antenna((100.0, 140.0), 0.0, 40.0, 1.5)]
    city = pad_city(make_city(blds, sky_bridges=bridges, antennas=ants), buildings=16, walls=128)
    return city, polys


def outside(polys, p):
    return all(not (poly.buffer(0.01).contains(Point(p[0], p[1])) and p[2] < h + 0.01)
               for poly, h in polys)  # fmt: skip


def random_points(rng, polys, n, h_range=(1.0, 70.0)):
    out = []
    while len(out) < n:
        p = np.array([rng.uniform(-15, 170), rng.uniform(-15, 170), rng.uniform(*h_range)])
        if outside(polys, p):
            out.append(p)
    return np.array(out)


def random_dirs(rng, n, el_deg=(3.0, 85.0)):
    az = rng.uniform(0, 2 * np.pi, n)
    el = np.deg2rad(rng.uniform(*el_deg, n))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)


# ------------------------------------------------------------------ reference (NumPy, scalar)
def ref_prism_hit(p0, d, t_max, fp, H):
    """Does p0 + t d, 0 < t < t_max, pass through the open prism fp x (0, H)?"""
    crossings = []
    V = len(fp)
    d0, d1 = float(d[0]), float(d[1])
    x0, y0 = float(p0[0]), float(p0[1])
    for k in range(V):
        (ax, ay), (bx, by) = fp[k], fp[(k + 1) % V]
        # solve [d, a - b] [t, r]^T = a - p0 by Cramer's rule
        det = d0 * (ay - by) - d1 * (ax - bx)
        if abs(det) < 1e-14:
            continue
        rx, ry = ax - x0, ay - y0
        t = (rx * (ay - by) - ry * (ax - bx)) / det
        r = (d0 * ry - d1 * rx) / det
        if 0.0 <= r < 1.0:
            crossings.append(t)
    crossings.sort()
    for k in range(0, len(crossings) - 1, 2):
        t0, t1 = max(crossings[k], 0.0), min(crossings[k + 1], t_max)
        if t0 >= t1:
            continue
        z0, z1 = p0[2] + t0 * d[2], p0[2] + t1 * d[2]
        if min(z0, z1) < H and max(z0, z1) > 0.0:
            return True
    return False


def ref_box_hit(p0, d, t_max, planes):
    """Cyrus-Beck: planes [(m, k)] with the box {x: m.x <= k}; open interior met?"""
    lo, hi = 0.0, t_max
    for m, k in planes:
        num, den = k - m @ p0, m @ d
        if abs(den) < 1e-14:
            if num <= 0:
                return False
            continue
        t = num / den
        if den > 0:
            hi = min(hi, t)
        else:
            lo = max(lo, t)
    return lo < hi


def box_planes(city):
    out = []
    for k in np.flatnonzero(city.bridge_mask):
        p0, p1 = city.bridge_p0[k], city.bridge_p1[k]
        ax = (p1 - p0) / np.linalg.norm(p1 - p0)
        nn = np.array([-ax[1], ax[0]])
        c = 0.5 * (p0 + p1)
        L, W = np.linalg.norm(p1 - p0) / 2, city.bridge_width_m[k] / 2
        t3, n3 = np.r_[ax, 0.0], np.r_[nn, 0.0]
        c3 = np.r_[c, 0.0]
        out.append([(t3, t3 @ c3 + L), (-t3, -(t3 @ c3) + L), (n3, n3 @ c3 + W),
                    (-n3, -(n3 @ c3) + W), (np.array([0, 0, 1.0]), city.bridge_top_m[k]),
                    (np.array([0, 0, -1.0]), -city.bridge_bottom_m[k])])  # fmt: skip
    for k in np.flatnonzero(city.antenna_mask):
        x, y = city.antenna_xy[k]
        r = city.antenna_radius_m[k]
        E = np.eye(3)
        out.append([(E[0], x + r), (-E[0], -(x - r)), (E[1], y + r), (-E[1], -(y - r)),
                    (E[2], city.antenna_top_m[k]), (-E[2], -city.antenna_base_m[k])])  # fmt: skip
    return out


_CACHE = {}


def _parts(city):
    key = id(city)
    if key not in _CACHE:
        bl = [(np.asarray(fp).tolist(), H, Polygon(fp).bounds) for fp, H in city.buildings()]
        _CACHE[key] = (city, bl, box_planes(city))
    return _CACHE[key][1:]


def ref_blocked(city, polys, p0, d, t_max):
    bl, boxes = _parts(city)
    for fp, H, _ in bl:
        if ref_prism_hit(p0, d, t_max, fp, H):
            return True
    return any(ref_box_hit(p0, d, t_max, pl) for pl in boxes)


def ref_reflection(city, polys, p, u):
    """(ok, excess) of the shortest clear single-bounce path off any wall."""
    best = math.inf
    for fp, H in city.buildings():
        V = len(fp)
        for k in range(V):
            a, b = fp[k], fp[(k + 1) % V]
            if np.linalg.norm(b - a) < 1e-9:
                continue
            t2 = (b - a) / np.linalg.norm(b - a)
            n = np.r_[-t2[1], t2[0], 0.0]
            a3 = np.r_[a, 0.0]
            dp = (p - a3) @ n
            img = p - 2 * dp * n  # the receiver's image in the wall plane
            un = u @ n
            if abs(un) < 1e-14:
                continue
            t = -((img - a3) @ n) / un
            if t <= 0:
                continue
            R = img + t * u
            r = (R[:2] - a) @ t2 / np.linalg.norm(b - a)
            if not (0 <= r <= 1 and 0 <= R[2] <= H):
                continue
            leg = R - p
            L = np.linalg.norm(leg)
            if ref_blocked(city, polys, p, leg / L, L - EPS):
                continue
            if ref_blocked(city, polys, R + EPS * u, u, math.inf):
                continue
            best = min(best, L - leg @ u)
    return (best < math.inf), (best if best < math.inf else 0.0)


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize("seed", [0, 1])
def test_line_of_sight_matches_reference(seed):
    city, polys = random_city(seed)
    sc = vis.scene_from_city(city)
    rng = np.random.default_rng(100 + seed)
    P = random_points(rng, polys, 250)
    U = random_dirs(rng, 250)
    got = np.asarray(_los(sc, P, U))
    ref = np.array(
        [not ref_blocked(city, polys, p, u, math.inf) for p, u in zip(P, U, strict=False)]
    )
    assert 0.1 < ref.mean() < 0.95  # both outcomes are well represented
    np.testing.assert_array_equal(got, ref)
    inside = np.asarray(_inside(sc, P))
    assert not inside.any()


@pytest.mark.parametrize("seed", [3, 4])
def test_segments_with_roofs_match_reference(seed):
    """Segments between outside points, and segments ending on a wall below its roof (the
    first leg of a reflection: it may enter a building through the roof)."""
    city, polys = random_city(seed)
    sc = vis.scene_from_city(city)
    rng = np.random.default_rng(200 + seed)
    n = 150
    P0 = random_points(rng, polys, n, (1.0, 90.0))
    P1 = random_points(rng, polys, n, (1.0, 90.0))
    walls = np.flatnonzero(city.wall_mask)
    W = rng.choice(walls, n)
    r = rng.uniform(0.05, 0.95, n)[:, None]
    on_wall = city.wall_p0[W] + r * (city.wall_p1[W] - city.wall_p0[W])
    on_wall = np.c_[on_wall, rng.uniform(0.05, 0.95, n) * city.wall_top_m[W]]
    half = n // 2
    P1[half:] = on_wall[half:]
    excl = np.where(np.arange(n) >= half, W, -1)
    D = P1 - P0
    L = np.linalg.norm(D, axis=-1)
    D = D / L[:, None]
    got = np.asarray(_seg(sc, P0, D, L, excl))
    ref = np.array(
        [ref_blocked(city, polys, p, d, t - EPS) for p, d, t in zip(P0, D, L, strict=False)]
    )
    assert 0.1 < ref.mean() < 0.95
    np.testing.assert_array_equal(got, ref)
    # roofs matter for the segments that end on a wall
    no_roof = np.asarray(_seg_nr(sc, P0, D, L, excl))
    assert np.any(ref[half:] & ~no_roof[half:])
    np.testing.assert_array_equal(no_roof[:half], ref[:half])


@pytest.mark.parametrize("seed", [5, 6])
def test_reflections_match_reference(seed):
    city, polys = random_city(seed)
    sc = vis.scene_from_city(city)
    rng = np.random.default_rng(300 + seed)
    P = random_points(rng, polys, 120, (1.0, 40.0))
    U = random_dirs(rng, 120, (5.0, 60.0))
    got = _refl(sc, P, U)
    ref = [ref_reflection(city, polys, p, u) for p, u in zip(P, U, strict=False)]
    ok_ref = np.array([r[0] for r in ref])
    ex_ref = np.array([r[1] for r in ref])
    assert 0.1 < ok_ref.mean() < 0.95
    np.testing.assert_array_equal(np.asarray(got.ok), ok_ref)
    np.testing.assert_allclose(np.asarray(got.excess_m), ex_ref, rtol=0, atol=1e-6)
    # excess = 2 d cos(el) |cos(az - az_n)| of the chosen wall (MODELS.md section 3)
    w = np.asarray(got.wall)[ok_ref]
    n = np.asarray(sc.wall_n)[w]
    a = np.asarray(sc.wall_a)[w]
    d = np.abs(np.sum((P[ok_ref, :2] - a) * n, -1))
    np.testing.assert_allclose(2 * d * np.abs(np.sum(U[ok_ref, :2] * n, -1)), ex_ref[ok_ref],
                               atol=1e-6)  # fmt: skip


def test_visibility_combines_mask_los_and_reflection():
    city, polys = random_city(7)
    sc = vis.scene_from_city(city)
    rng = np.random.default_rng(7)
    P = random_points(rng, polys, 30, (1.0, 30.0))
    U = random_dirs(rng, 12, (-20.0, 85.0))
    S = 2.2e7 * U  # satellites far along the directions from the origin
    v = vis.visibility_batch(sc, P, S, nlos="reflect", max_reflectors=None, max_nlos_sats=None)
    vx = vis.visibility_batch(sc, P, S, nlos="exclude")
    el = np.asarray(v.el_rad)
    np.testing.assert_array_equal(np.asarray(v.above_mask), el > np.deg2rad(10.0))
    np.testing.assert_array_equal(np.asarray(vx.received), np.asarray(v.los))
    assert not np.any(np.asarray(v.los) & np.asarray(v.nlos))
    assert np.all(np.asarray(v.received) <= np.asarray(v.above_mask))
    assert np.all((np.asarray(v.excess_m) > 0) == np.asarray(v.nlos))
    assert np.asarray(v.nlos).sum() > 0 and np.asarray(v.los).sum() > 0
    # the default candidate cap (8) finds the same reflections here
    v8 = vis.visibility_batch(sc, P, S, nlos="reflect")
    agree = np.mean(np.asarray(v8.nlos) == np.asarray(v.nlos))
    assert agree > 0.97
    # a receiver inside a building receives nothing
    fp, H = city.buildings()[0]
    inside_p = np.r_[Polygon(fp).representative_point().coords[0], H / 2]
    vi = vis.visibility_batch(sc, inside_p[None], S, nlos="reflect")
    assert bool(vi.inside[0]) and not np.any(np.asarray(vi.received))
