"""Generators and presets: determinism, the paper's flights (Table 3, Sec. V.C)."""

import numpy as np
import pytest

from urbannav.city import generate
from urbannav.city.classify import classify
from urbannav.errors import InputError
from urbannav.report.paths import path_from_spec, sinusoid


def flight(alt):
    return sinusoid(alt, 0.0, n=601)  # x_N 5..605 along x_E = 0


@pytest.mark.parametrize(
    "name,alt_m,expect_alt", [("high-canyon", 75.0, 2), ("low-canyon", 50.0, 3)]
)
def test_canyon_presets_along_the_whole_flight(name, alt_m, expect_alt):
    c = generate.preset(name)
    a, s = (np.asarray(v) for v in classify(c, flight(alt_m)))
    assert np.all(a == expect_alt)
    a0, s0 = classify(c, np.array([[5.0, 0.0, alt_m], [100.0, 0.0, alt_m]]))
    assert np.asarray(s0).tolist() == [1, 1]
    assert set(np.asarray(s).tolist()) == {1, 2}  # blocks and intersections


def test_open_preset_is_alt1_everywhere():
    a, _ = classify(generate.preset("open"), flight(125.0))
    assert np.all(np.asarray(a) == 1)


def test_realistic_preset_against_sinusoidal_paths():
    c = generate.preset("realistic")
    assert c.n_sky_bridges >= 2 and c.n_antennas >= 2
    const = np.asarray(classify(c, flight(75.0))[0])
    up = path_from_spec("sinusoid-up:75")
    down = path_from_spec("sinusoid-down:75")
    a_up, sl = (np.asarray(v) for v in classify(c, up))
    a_dn = np.asarray(classify(c, down)[0])
    xn = up[:, 0]
    block2 = (xn >= 170) & (xn <= 320)
    block3_first_half = (xn >= 340) & (xn <= 415)
    assert np.all(a_dn[block2] == 1)  # descending first: above all buildings
    assert np.mean(a_up[block2] == 2) > 0.8  # climbing first: mostly below the roofs
    assert np.any(a_up[block3_first_half] == 1)  # climbs above all in the 3rd block
    assert np.mean(a_up[(xn >= 340) & (xn <= 490)] == 1) < 0.6  # ... briefly
    assert np.mean(const == 2) > 0.7
    assert 3 in sl  # the park gives a one-sided block


def test_generators_deterministic_and_seeded():
    a = generate.grid(seed=5)
    b = generate.grid(seed=5)
    c = generate.grid(seed=6)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.bldg_height_m, c.bldg_height_m)
    k = generate.canyon(height_min_m=30.0, height_max_m=40.0, seed=9)
    h = k.bldg_height_m[k.bldg_mask]
    assert h.min() == 30.0 and h.max() == 40.0
    np.testing.assert_array_equal(k.block_shortest_m[k.block_mask], 30.0)


@pytest.mark.parametrize(
    "fun,kw",
    [
        (generate.canyon, {"street_width_m": -1.0}),
        (generate.canyon, {"height_min_m": 80.0, "height_max_m": 60.0}),
        (generate.canyon, {"n_blocks": 0}),
        (generate.grid, {"alley_m": 100.0}),
        (generate.grid, {"sky_bridges": ((10.0, 9, 1.0, 2.0),)}),
    ],
)
def test_bad_parameters_raise_input_error(fun, kw):
    with pytest.raises(InputError):
        fun(**kw)


def test_unknown_preset():
    with pytest.raises(InputError, match="unknown city preset"):
        generate.preset("atlantis")
    assert set(generate.PRESETS) == {"open", "high-canyon", "low-canyon", "realistic", "helsinki"}
