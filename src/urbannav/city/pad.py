"""Cities padded to common array shapes, so that the closed loops of cities of different sizes
share one compiled program (:mod:`urbannav.sim.runners`). Padded entries are masked (false masks,
zero sizes, index ``-1`` for ``bldg_block`` / ``wall_bldg``, reach 1 m for ``block_reach_m``),
so the results do not change."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def _fill(name: str, dtype: np.dtype) -> Any:
    if np.dtype(dtype) == np.dtype(bool):
        return False
    if name in ("bldg_block", "wall_bldg"):
        return -1
    if name == "block_reach_m":
        return 1.0
    return 0


def pad_cities(cities: Sequence[Any]) -> list[Any]:
    """The cities with every array padded (masked entries) to the common largest shape."""
    if not cities:
        return []
    fields = cities[0]._fields
    out = [c._asdict() for c in cities]
    for name in fields:
        arrs = [np.asarray(c[name]) for c in out]
        if any(a.ndim != arrs[0].ndim for a in arrs):
            continue
        target = tuple(max(a.shape[i] for a in arrs) for i in range(arrs[0].ndim))
        for c, a in zip(out, arrs, strict=True):
            if a.shape != target:
                pad = [(0, t - s) for s, t in zip(a.shape, target, strict=True)]
                c[name] = np.pad(a, pad, constant_values=_fill(name, a.dtype))
    return [type(cities[0])(**c) for c in out]


def city_shapes(city: Any) -> dict[str, tuple[int, ...]]:
    """``field -> array shape`` of a city (what :func:`pad_to` takes)."""
    return {name: tuple(np.shape(getattr(city, name))) for name in city._fields}


def pad_to(city: Any, shapes: dict[str, Sequence[int]]) -> Any:
    """``city`` with each array named in ``shapes`` padded (masked entries, as
    :func:`pad_cities`) to that shape; the shapes are at least the city's own."""
    d = city._asdict()
    for name, target in shapes.items():
        a = np.asarray(d[name])
        target = tuple(int(t) for t in target)
        if a.ndim != len(target) or a.shape == target:
            continue
        if any(t < n for n, t in zip(a.shape, target, strict=True)):
            raise ValueError(f"city.{name}: cannot pad {a.shape} to the smaller {target}")
        pad = [(0, t - n) for n, t in zip(a.shape, target, strict=True)]
        d[name] = np.pad(a, pad, constant_values=_fill(name, a.dtype))
    return type(city)(**d)
