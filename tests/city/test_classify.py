"""ALT/SL classification (paper Sec. III.D, Figs. 8-9) on hand-built cities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.city.classify import classify
from urbannav.city.model import mirror_east_west, rotate, translate


def cls(city, pts):
    a, s = classify(city, jnp.asarray(pts, dtype=jnp.float64))
    return np.asarray(a), np.asarray(s)


def test_mid_block_between_two_walls_is_sl1_and_alt_by_height(city):
    # block A: buildings 40..80 m; ALT-1 above 80, ALT-2 between, ALT-3 below 40
    alt, sl = cls(city, [[30, 0, 90], [30, 0, 60], [30, 0, 20], [30, 3, 80.0], [30, -9, 40.0]])
    assert sl.tolist() == [1, 1, 1, 1, 1]
    assert alt.tolist() == [1, 2, 3, 2, 2]  # the tallest/shortest themselves are ALT-2


def test_intersection_is_sl2_with_bordering_buildings(city):
    # bordering: block A rows (40..80) and block B (30..90): range 30..90
    alt, sl = cls(city, [[110, 0, 95], [110, 0, 85], [110, 0, 25], [110, 5, 35]])
    assert sl.tolist() == [2, 2, 2, 2]
    assert alt.tolist() == [1, 2, 3, 2]


def test_one_sided_block_is_sl3(city):
    alt, sl = cls(city, [[150, 0, 50], [150, 8, 95], [150, -5, 10]])
    assert sl.tolist() == [3, 3, 3]
    assert alt.tolist() == [2, 1, 3]


def test_open_space_is_alt1(city):
    alt, sl = cls(city, [[1000, 1000, 1.0], [-500, 0, 0.5], [30, 200, 2.0]])
    assert alt.tolist() == [1, 1, 1]
    assert sl.tolist() == [2, 2, 2]  # documented default


def test_over_a_block_uses_that_block(city):
    alt, sl = cls(city, [[30, -20, 85], [30, -20, 60]])
    assert alt.tolist() == [1, 2] and sl.tolist() == [1, 1]


def test_sky_bridge_and_antenna_do_not_change_classes(city):
    # under the bridge (x_N = 50, 20..24 m) and beside the antenna (up to 75 m)
    no_extras = city._replace(
        bridge_mask=np.zeros_like(city.bridge_mask), antenna_mask=np.zeros_like(city.antenna_mask)
    )
    pts = [[50, 0, 10], [50, 0, 22], [80, 8, 70], [80, 8, 78]]
    a1, s1 = cls(city, pts)
    a0, s0 = cls(no_extras, pts)
    np.testing.assert_array_equal(a1, a0)
    np.testing.assert_array_equal(s1, s0)
    assert a1.tolist() == [3, 3, 2, 2] and s1.tolist() == [1, 1, 1, 1]


def _random_points(rng, n=400):
    return np.stack([rng.uniform(-60, 260, n), rng.uniform(-60, 60, n), rng.uniform(0, 100, n)], -1)


def test_translation_invariance(city, rng):
    pts = _random_points(rng)
    d = np.array([1234.5, -876.25])
    a0, s0 = cls(city, pts)
    moved = pts.copy()
    moved[:, :2] += d
    a1, s1 = cls(translate(city, *d), moved)
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(s0, s1)
    assert set(s0.tolist()) == {1, 2, 3} and set(a0.tolist()) == {1, 2, 3}


@pytest.mark.parametrize("angle", [0.3, np.pi / 2, 2.5])
def test_rotation_invariance_any_street_orientation(city, rng, angle):
    pts = _random_points(rng)
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    turned = pts.copy()
    turned[:, :2] = pts[:, :2] @ rot.T
    a0, s0 = cls(city, pts)
    a1, s1 = cls(rotate(city, angle), turned)
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(s0, s1)


def test_mirror_invariance(city, rng):
    pts = _random_points(rng)
    a0, s0 = cls(city, pts)
    m = pts * np.array([1, -1, 1])
    a1, s1 = cls(mirror_east_west(city), m)
    np.testing.assert_array_equal(a0, a1)
    np.testing.assert_array_equal(s0, s1)


def test_jit_vmap_batch_shapes_and_dtypes(city, rng):
    pts = _random_points(rng, 24).reshape(2, 3, 4, 3)
    a, s = classify(city, pts)
    assert a.shape == (2, 3, 4) and a.dtype == jnp.int32 and s.dtype == jnp.int32
    aj, sj = jax.jit(lambda p: classify(city, p))(pts)
    av, sv = jax.vmap(lambda p: classify(city, p))(pts.reshape(-1, 3))
    np.testing.assert_array_equal(a, aj)
    np.testing.assert_array_equal(a.reshape(-1), av)
    np.testing.assert_array_equal(s.reshape(-1), sv)
    a32, s32 = classify(city, pts.astype(np.float32))
    # float32 agrees away from class boundaries (all random points here)
    np.testing.assert_array_equal(a, a32)
    np.testing.assert_array_equal(s, s32)
    a0, s0 = classify(city, jnp.array([30.0, 0.0, 60.0]))
    assert a0.shape == () and int(a0) == 2 and int(s0) == 1
