"""The world of one scenario at set-up: its city and its route, built once.

Validating a scenario (:mod:`urbannav.config`) never builds a city. What needs the city comes
here, in the set-up layer: :func:`prepare` builds the scenario's city once, plans and checks a
route scenario's route once (``guidance.profile = "route"``, :func:`urbannav.city.routing.
route_in_city`), and fills in the default duration (a route without ``montecarlo.duration_s``
flies its route's flight time). The :class:`World` it returns goes on to the checks
(:func:`urbannav.sim.setup.check_scenario`) and the model (:func:`urbannav.sim.setup.
build_model`, through ``city=`` and ``route=``), so that one ``urbannav run`` builds one city
and plans one route.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from urbannav.city.build import city_from_spec
from urbannav.city.model import City
from urbannav.city.routing import CityRoute, check_start, osm_path_of, route_in_city
from urbannav.config import Scenario, scenario_from_dict, scenario_to_dict
from urbannav.errors import InputError
from urbannav.vehicle.params import aircraft


class World(NamedTuple):
    """One scenario's set-up inputs that need its city, each made once.

    ``scenario``: with every set-up default filled in (a route's default duration);
    ``city``: its city, unpadded (:func:`build_city`; ``None`` where the checks did not need it
    and the model builds it); ``route``: the planned and checked
    :class:`~urbannav.city.routing.CityRoute` of a route scenario (``None`` for the paper's
    profiles); ``base_dir``: the folder its relative paths refer to."""

    scenario: Scenario
    city: City | None
    route: CityRoute | None = None
    base_dir: str | None = None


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


def duration_of_route(scenario: Scenario, route_s: float) -> float:
    """The duration a route scenario gets when ``montecarlo.duration_s`` is not given: its
    route's flight time ``route_s = L / V`` floored to the recording grid
    ``rec = record_every_steps * dt_s``: ``floor(route_s / rec) * rec``, so that the flight ends
    on a record and never flies past the route's end (nothing flown past the end is left to
    check)."""
    rec = scenario.output.record_every_steps * scenario.montecarlo.dt_s
    n_rec = math.floor(route_s / rec + 1e-9)
    if n_rec < 1:
        raise InputError(
            f"the route takes {route_s:.2f} s, shorter than one record ({rec:g} s)",
            field="guidance.route",
        )
    return round(n_rec * rec, 9)


class WorldCache:
    """Cities and planned routes by what they are made from, for the scenarios of one study
    (an explicit object, not module state): a study's points mostly differ in fields that
    neither the city nor the route reads (a sensor's noise, the filter), and each point's
    checks would otherwise build its city and plan its route again (measured: 88 points of
    ``studies/gnss_defences.toml``, 44 on a Helsinki street route, 95 s of ``urbannav sweep
    --check``, 90 s of it cities and routes). A city is keyed by its ``[city]`` section and
    folder; a route by that, the ``[guidance]`` section, the aircraft and the distance
    flown. Neither is changed after it is made (nothing in the package assigns to a
    ``City`` or a ``CityRoute``), so a point may get the same object another point got."""

    def __init__(self) -> None:
        self._cities: dict[str, Any] = {}
        self._routes: dict[str, CityRoute] = {}

    @staticmethod
    def _city_key(scenario: Scenario, base_dir: str | None) -> str:
        return repr((sorted(city_spec(scenario).items()), base_dir))

    def city(self, scenario: Scenario, base_dir: str | None) -> City:
        key = self._city_key(scenario, base_dir)
        if key not in self._cities:
            self._cities[key] = build_city(scenario, base_dir)
        return self._cities[key]

    def route(self, scenario: Scenario, base_dir, city, params, flight_m) -> CityRoute:
        v = scenario.vehicle
        key = repr((
            self._city_key(scenario, base_dir),
            scenario.guidance.model_dump_json(),
            v.params,
            sorted(v.overrides.items()),
            flight_m,
        ))  # fmt: skip
        if key not in self._routes:
            self._routes[key] = route_in_city(
                scenario.guidance, city, params, osm_path=osm_path_of(scenario), flight_m=flight_m
            )
        return self._routes[key]


def prepare(
    scenario: Scenario,
    base_dir: str | None = None,
    *,
    city: Any = None,
    cache: WorldCache | None = None,
) -> World:
    """The scenario's :class:`World`: its city (built, or ``city`` as given), and for a route
    scenario its route planned and checked once in that city, the default duration filled in
    where ``montecarlo.duration_s`` is unset (:func:`duration_of_route`; the straight past the
    route's end is checked for a given duration), and the start on the route checked
    (:func:`urbannav.city.routing.check_start`). ``cache``: take the city and the route from
    it where another scenario made them (:class:`WorldCache`). Raises :class:`InputError`
    naming the field."""
    if city is None:
        city = build_city(scenario, base_dir) if cache is None else cache.city(scenario, base_dir)
    if scenario.guidance.profile != "route":
        return World(scenario, city, None, base_dir)  # only a route's duration is unset
    params = aircraft(scenario.vehicle.params, **scenario.vehicle.overrides)
    g = scenario.guidance
    flight_m = None if scenario.duration_unset else scenario.montecarlo.duration_s * g.airspeed_mps
    if cache is None:
        cr = route_in_city(g, city, params, osm_path=osm_path_of(scenario), flight_m=flight_m)
    else:
        cr = cache.route(scenario, base_dir, city, params, flight_m)
    if scenario.duration_unset:
        data = scenario_to_dict(scenario)
        data.setdefault("montecarlo", {})["duration_s"] = duration_of_route(
            scenario, cr.route.duration_s()
        )
        scenario = scenario_from_dict(data)
    check_start(scenario, cr)
    return World(scenario, city, cr, base_dir)


def resolve(scenario: Scenario, base_dir: str | None = None, *, city: Any = None) -> Scenario:
    """``scenario`` with every set-up default filled in (:func:`prepare`'s ``scenario``: a
    route without ``montecarlo.duration_s`` gets :func:`duration_of_route`). Raises
    :class:`InputError` naming the field. A scenario with its duration set is returned as it
    is (no city is built)."""
    if not scenario.duration_unset:
        return scenario
    return prepare(scenario, base_dir, city=city).scenario
