"""Wall distance (the paper's L, Eq. 5) and line of sight."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from shapely import contains_xy
from shapely.geometry import Polygon

from urbannav.city import generate
from urbannav.city.geometry import inside_building, line_of_sight, wall_distance, wall_hit
from urbannav.city.model import mirror_east_west
from urbannav.errors import InputError


@pytest.fixture(scope="module")
def canyon():
    # street 20 m wide centred on x_E = 0, walls at x_E = +-10, roofs 50..100 m
    return generate.canyon(street_width_m=20.0, height_min_m=50.0, height_max_m=100.0, seed=3)


def test_wall_distance_hand_computation_in_canyon(canyon):
    x_e = np.array([0.0, 2.5, -4.0, 9.0])
    pos = np.stack([np.full(4, 75.0), x_e, np.full(4, 40.0)], -1)
    right = wall_distance(canyon, pos, np.zeros(4), +1)
    left = wall_distance(canyon, pos, np.zeros(4), -1)
    np.testing.assert_allclose(right, 10.0 - x_e, rtol=0, atol=1e-12)
    np.testing.assert_allclose(left, 10.0 + x_e, rtol=0, atol=1e-12)
    # turned heading: the perpendicular distance is unchanged, the ray is longer
    psi = np.full(4, 0.2)
    L, rng = wall_hit(canyon, pos, psi, +1)
    np.testing.assert_allclose(L, 10.0 - x_e, atol=1e-9)
    np.testing.assert_allclose(rng, (10.0 - x_e) / np.cos(0.2), atol=1e-9)
    # heading south: right is west
    np.testing.assert_allclose(
        wall_distance(canyon, pos, np.full(4, np.pi), +1), 10.0 + x_e, atol=1e-9
    )


def test_wall_distance_inf_above_roofs_in_intersections_and_beyond_range(canyon):
    pos = np.array([[75.0, 0.0, 130.0], [160.0, 0.0, 40.0], [75.0, 0.0, 40.0]])
    L = wall_distance(canyon, pos, np.zeros(3), +1, max_range_m=8.0)
    assert np.all(np.isinf(L))
    assert np.isfinite(wall_distance(canyon, pos[2], 0.0, +1, max_range_m=12.0))


def test_wall_lower_than_aircraft_is_not_seen(city):
    # hand city block A: west roofs 40 (x_N < 50) and 80 m, east roofs 50 (x_N < 60) and 60 m
    pos = np.array([[25.0, 0.0, 45.0], [25.0, 0.0, 35.0]])
    left = wall_distance(city, pos, np.zeros(2), -1)
    right = wall_distance(city, pos, np.zeros(2), +1)
    assert np.isinf(left[0]) and left[1] == pytest.approx(10.0)
    np.testing.assert_allclose(right, [10.0, 10.0])


def test_mirror_swaps_left_and_right(rng):
    city = generate.preset("realistic")
    n = 200
    pos = np.stack([rng.uniform(0, 600, n), rng.uniform(-9, 9, n), rng.uniform(1, 90, n)], -1)
    psi = rng.uniform(-0.4, 0.4, n)
    m = mirror_east_west(city)
    pos_m = pos * np.array([1, -1, 1])
    for side in (-1, 1):
        a = np.asarray(wall_distance(city, pos, psi, side))
        b = np.asarray(wall_distance(m, pos_m, -psi, -side))
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert np.isfinite(a).mean() > 0.5


def test_wall_distance_jit_vmap_and_bad_side(canyon):
    pos = jnp.array([[75.0, 1.0, 40.0], [80.0, -1.0, 40.0]])
    f = jax.jit(lambda p, s: wall_distance(canyon, p, s, 1))
    np.testing.assert_allclose(f(pos, jnp.zeros(2)), [9.0, 11.0])
    v = jax.vmap(lambda p: wall_distance(canyon, p, 0.0, -1))(pos)
    np.testing.assert_allclose(v, [11.0, 9.0])
    with pytest.raises(InputError):
        wall_distance(canyon, pos, jnp.zeros(2), 0)


def test_line_of_sight_blocked_through_building_clear_above(city):
    p0 = np.array([[30.0, 0.0, 30.0], [30.0, 0.0, 85.0], [30.0, -50.0, 30.0], [30, 0, 30.0]])
    p1 = np.array([[30.0, 50.0, 30.0], [30.0, -60.0, 85.0], [30.0, -20.0, 30.0], [90, 0, 30.0]])
    los = np.asarray(line_of_sight(city, p0, p1))
    # through the east row (50 m roof); over the west row (40 m roof) at 85 m;
    # ending inside the west building; along the street below nothing
    assert los.tolist() == [False, True, False, True]


def test_line_of_sight_sky_bridge_and_antenna(city):
    up = np.asarray(
        line_of_sight(
            city, [[50.0, 0.0, 5.0], [40.0, 0.0, 5.0]], [[50.0, 0.0, 200.0], [40.0, 0.0, 200.0]]
        )
    )
    assert up.tolist() == [False, True]  # under the bridge / beside it
    # past the antenna at (80, 20), 60..75 m
    mast = np.asarray(
        line_of_sight(
            city, [[80.0, 0.0, 70.0], [80.0, 0.0, 80.0]], [[80.0, 40.0, 70.0], [80.0, 40.0, 80.0]]
        )
    )
    assert mast.tolist() == [False, True]


def _brute_force_blocked(city, p0, p1, n=4000):
    """Independent truth: sample the segment densely, test points against shapely
    footprints, the bridge and antenna boxes."""
    s = np.linspace(0, 1, n)[:, None]
    pts = p0 + s * (p1 - p0)
    for fp, h in city.buildings():
        poly = Polygon(fp)
        if np.any(contains_xy(poly, pts[:, 0], pts[:, 1]) & (pts[:, 2] < h)):
            return True
    for i in np.flatnonzero(city.bridge_mask):
        a, b = city.bridge_p0[i], city.bridge_p1[i]
        t = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([-t[1], t[0]])
        d = pts[:, :2] - 0.5 * (a + b)
        u, v = d @ t, d @ nrm
        inb = (np.abs(u) <= np.linalg.norm(b - a) / 2) & (np.abs(v) <= city.bridge_width_m[i] / 2)
        if np.any(
            inb & (pts[:, 2] >= city.bridge_bottom_m[i]) & (pts[:, 2] <= city.bridge_top_m[i])
        ):
            return True
    for i in np.flatnonzero(city.antenna_mask):
        d = np.abs(pts[:, :2] - city.antenna_xy[i])
        if np.any(
            np.all(d <= city.antenna_radius_m[i], -1)
            & (pts[:, 2] >= city.antenna_base_m[i])
            & (pts[:, 2] <= city.antenna_top_m[i])
        ):
            return True
    return False


def test_line_of_sight_matches_dense_sampling(city, rng):
    n = 150
    p0 = np.stack([rng.uniform(-40, 240, n), rng.uniform(-40, 40, n), rng.uniform(0, 100, n)], -1)
    p1 = np.stack([rng.uniform(-40, 240, n), rng.uniform(-40, 40, n), rng.uniform(0, 100, n)], -1)
    los = np.asarray(line_of_sight(city, p0, p1))
    truth = np.array([not _brute_force_blocked(city, a, b) for a, b in zip(p0, p1, strict=True)])
    # dense sampling can miss a grazing crossing; allow at most one such disagreement
    assert np.sum(los != truth) <= 1
    assert 0.1 < truth.mean() < 0.9


def test_inside_building(city):
    pts = np.array([[25.0, -20.0, 39.0], [25.0, -20.0, 41.0], [25.0, 0.0, 1.0], [80.0, 20.0, 59.0]])
    assert np.asarray(inside_building(city, pts)).tolist() == [True, False, False, True]
