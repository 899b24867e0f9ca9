"""Hand-built cities with known answers for the city tests."""

import numpy as np
import pytest

from urbannav.city.model import Antenna, Block, Building, SkyBridge, box, make_city


def hand_city():
    """A 20 m street along x_E = 0.

    Block pair A (x_N 0..100): west row x_E -30..-10 with roofs 40 and 80 m, east row
    x_E 10..30 with roofs 50 and 60 m. Intersection x_N 100..120. Block B (x_N 120..220):
    west row only (roofs 30 and 90 m), a park to the east. A sky bridge over x_N = 50
    between 20 and 24 m; an antenna at (60, 20) on the 60 m roof up to 75 m.
    """
    bl = [
        Building(box(0, 50, -30, -10), 40.0),
        Building(box(50, 100, -30, -10), 80.0),
        Building(box(0, 60, 10, 30), 50.0),
        Building(box(60, 100, 10, 30), 60.0),
        Building(box(120, 170, -30, -10), 30.0),
        Building(box(170, 220, -30, -10), 90.0),
    ]
    blocks = [
        Block(box(0, 100, -30, -10), reach_m=20.0),
        Block(box(0, 100, 10, 30), reach_m=20.0),
        Block(box(120, 220, -30, -10), reach_m=20.0),
    ]
    return make_city(
        bl,
        blocks,
        streets=[((-20, 0), (240, 0), 20.0)],
        intersections=[box(100, 120, -10, 10)],
        sky_bridges=[SkyBridge((50, -10), (50, 10), 4.0, 20.0, 24.0)],
        antennas=[Antenna((80, 20), 60.0, 75.0, 0.5)],
    )


@pytest.fixture
def city():
    return hand_city()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
