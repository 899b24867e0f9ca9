"""The world of one scenario at set-up: its city, and what needs the city before the model.

Validating a scenario (:mod:`urbannav.config`) never builds a city. What does need it comes
here, in the set-up layer: the default duration of a route scenario (``guidance.profile =
"route"`` without ``montecarlo.duration_s``) is its route's flight time, so :func:`resolve`
builds the city and plans the route. :func:`urbannav.sim.model.build_model` then plans the
guidance on the same (unpadded) city it is given or builds.
"""

from __future__ import annotations

import math
from typing import Any

from urbannav.city.build import city_from_spec
from urbannav.city.model import City
from urbannav.city.routing import route_duration_s
from urbannav.config import Scenario, scenario_from_dict, scenario_to_dict
from urbannav.errors import InputError
from urbannav.vehicle.params import AircraftParams


def city_spec(scenario: Scenario) -> dict[str, Any]:
    """The ``[city]`` section in the flat form of :func:`urbannav.city.build.city_from_spec`."""
    c = scenario.city
    if c.preset is not None:
        return {"preset": c.preset}
    if c.generator is not None:
        spec: dict[str, Any] = {"generator": c.generator, **c.params}
        if c.generator != "open":
            spec.setdefault("seed", c.seed)
        return spec
    return {
        "loader": c.loader,
        "path": c.path,
        "storey_height_m": c.storey_height_m,
        "default_height_m": c.default_height_m,
        **c.params,
    }


def build_city(scenario: Scenario, base_dir: str | None = None):
    """The scenario's city (Sec. III.B) as the city subpackage's pytree."""

    return city_from_spec(city_spec(scenario), base_dir=base_dir)


def default_duration_s(
    scenario: Scenario, city: City, params: AircraftParams | None = None
) -> float:
    """The duration a route scenario gets when ``montecarlo.duration_s`` is not given: the
    route's flight time in ``city`` at its airspeed, ``t_route = L / V``
    (:func:`urbannav.city.routing.route_duration_s`), floored to the recording grid
    ``rec = record_every_steps * dt_s``: ``floor(t_route / rec) * rec``, so that the flight ends
    on a record and never flies past the route's end."""
    mc = scenario.montecarlo
    rec = scenario.output.record_every_steps * mc.dt_s
    t_route = route_duration_s(scenario, city, params)
    n_rec = math.floor(t_route / rec + 1e-9)
    if n_rec < 1:
        raise InputError(
            f"the route takes {t_route:.2f} s, shorter than one record ({rec:g} s)",
            field="guidance.route",
        )
    return round(n_rec * rec, 9)


def resolve(scenario: Scenario, base_dir: str | None = None, *, city: Any = None) -> Scenario:
    """``scenario`` with every set-up default filled in: a route without
    ``montecarlo.duration_s`` (:attr:`urbannav.config.Scenario.duration_unset`) gets
    :func:`default_duration_s` (this builds the city, or takes ``city``, and plans the route, so
    the route's errors appear here); any other scenario is returned as it is. ``base_dir``: the
    folder the scenario's relative paths refer to. Raises :class:`InputError` naming the field."""
    if not scenario.duration_unset:
        return scenario
    city = build_city(scenario, base_dir) if city is None else city
    data = scenario_to_dict(scenario)
    data.setdefault("montecarlo", {})["duration_s"] = default_duration_s(scenario, city)
    return scenario_from_dict(data)
