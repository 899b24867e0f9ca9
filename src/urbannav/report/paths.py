"""Flight paths for drawing: ``(n, 3)`` arrays of [x_N, x_E, h] (set-up; ``urbannav city render
--path`` and the report's figures).

Specs (the paper's flights, Table 3 and Sec. V.C: start x_N = 5 m, 600 m north along
x_E = 0):

- ``centreline:H``: constant altitude H;
- ``sinusoid-up:H[:AMP[:WAVELENGTH]]``: h = H + AMP sin(2 pi s / WAVELENGTH),
  s = x_N - 5 (test 5, climbing first); ``sinusoid-down``: H - AMP sin(...) (test 6).
  Defaults AMP = 12 m, WAVELENGTH = 340 m (our reading, docs/paper-notes.md);
- ``route:FILE.toml``: the planned route of a scenario with ``[guidance] profile = "route"``
  (waypoints or streets, smoothed and checked as the run would; :mod:`urbannav.city.routing`),
  sampled every metre of ground distance;
- otherwise a CSV file with columns x_N, x_E, h (a header line is optional).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from urbannav.city.routing import osm_path_of, route_in_city
from urbannav.config import load_scenario
from urbannav.errors import InputError
from urbannav.sim.world import build_city
from urbannav.vehicle.params import aircraft

START_N_M = 5.0
LENGTH_M = 600.0
AMPLITUDE_M = 12.0
WAVELENGTH_M = 340.0


def sinusoid(
    alt_m: float,
    amplitude_m: float = AMPLITUDE_M,
    wavelength_m: float = WAVELENGTH_M,
    *,
    n: int = 601,
    start_n_m: float = START_N_M,
    length_m: float = LENGTH_M,
) -> np.ndarray:
    """``(n, 3)`` path with h = alt + amp sin(2 pi (x_N - start) / wavelength) along x_E = 0."""
    s = np.linspace(0.0, length_m, n)
    h = alt_m + amplitude_m * np.sin(2 * np.pi * s / wavelength_m)
    return np.stack([start_n_m + s, np.zeros_like(s), h], axis=-1)


def path_from_spec(spec: str, *, n: int = 601) -> np.ndarray:
    """Parse a path spec (see module doc) into ``(n, 3)`` (CSV: its own length)."""
    kind, _, rest = spec.partition(":")
    if kind == "route":
        return route_path(rest)
    if kind in ("centreline", "centerline", "sinusoid-up", "sinusoid-down") and rest:
        try:
            vals = [float(v) for v in rest.split(":")]
        except ValueError:
            raise InputError("path numbers must be numbers", field="--path", value=spec) from None
        if kind.startswith("centre") or kind.startswith("center"):
            if len(vals) != 1:
                raise InputError("centreline takes one altitude", field="--path", value=spec)
            return sinusoid(vals[0], 0.0, n=n)
        if not 1 <= len(vals) <= 3 or (len(vals) == 3 and vals[2] <= 0):
            raise InputError("sinusoid takes H[:AMP[:WAVELENGTH>0]]", field="--path", value=spec)
        alt, amp, lam = (vals + [AMPLITUDE_M, WAVELENGTH_M][len(vals) - 1 :])[:3]
        return sinusoid(alt, amp if kind == "sinusoid-up" else -amp, lam, n=n)
    p = Path(spec)
    if not p.is_file():
        raise InputError(
            "not a path spec (centreline:H, sinusoid-up:H, sinusoid-down:H) or a CSV file",
            field="--path",
            value=spec,
        )
    try:
        rows = [ln for ln in p.read_text().splitlines() if ln.strip()]
        if rows and not rows[0].lstrip()[:1].replace("-", "").replace(".", "").isdigit():
            rows = rows[1:]
        data = np.array([[float(v) for v in r.split(",")] for r in rows], dtype=float)
    except ValueError:
        raise InputError("CSV must hold numbers x_N,x_E,h", file=spec) from None
    if data.ndim != 2 or data.shape[1] != 3 or len(data) < 2:
        raise InputError("CSV needs >= 2 rows of x_N,x_E,h", file=spec, value=data.shape)
    return data


def route_path(scenario_file: str, ds_m: float = 1.0) -> np.ndarray:
    """``(k, 3)`` [x_N, x_E, h] of the route planned for a route scenario (see module doc)."""
    if not scenario_file.endswith(".toml"):
        raise InputError("route: takes a scenario .toml", field="--path", value=scenario_file)
    sc = load_scenario(scenario_file, [])
    if sc.guidance.profile != "route":
        raise InputError(
            "the scenario's guidance is not a route", field="guidance.profile", file=scenario_file
        )
    params = aircraft(sc.vehicle.params, **sc.vehicle.overrides)
    try:
        cr = route_in_city(sc.guidance, build_city(sc), params, osm_path=osm_path_of(sc))
    except InputError as err:
        err.file = err.file or scenario_file
        raise
    return cr.route.sample(ds_m)
