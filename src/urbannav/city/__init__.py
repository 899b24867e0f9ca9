"""Urban environments (paper Sec. III.B, III.D): city model, generators, loaders,
ALT/SL classification, geometry queries and rendering."""

from urbannav.city.classify import classify
from urbannav.city.generate import PRESETS, canyon, grid, open_space, preset
from urbannav.city.geometry import line_of_sight, wall_distance
from urbannav.city.model import City

__all__ = [
    "City",
    "PRESETS",
    "canyon",
    "classify",
    "grid",
    "line_of_sight",
    "open_space",
    "preset",
    "wall_distance",
]
