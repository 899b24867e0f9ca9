"""One city and one route per scenario at set-up (issue 30: ``sim.world.prepare``).

Before the ``World`` a ``urbannav run`` of a route scenario built its city three times and
planned its route three times (``resolve``, ``check_scenario``'s route check, ``build_model``'s
guidance plan). The counts here wrap the functions that do the work, at every name the set-up
layer reaches them by.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import urbannav.city.routing as routing
import urbannav.sim.world as world_mod
from urbannav.config import load_scenario
from urbannav.sim.setup import check_scenario
from urbannav.sweeps.point import build_point_model
from urbannav.vehicle.params import aircraft

ROOT = Path(__file__).resolve().parents[2]
ROUTE = ROOT / "scenarios" / "examples" / "realistic_route.toml"


@pytest.fixture
def counts(monkeypatch):
    n = {"route": 0, "city": 0}
    plan, build = routing.route_in_city, world_mod.city_from_spec

    def counted_route(*a, **k):
        n["route"] += 1
        return plan(*a, **k)

    def counted_city(*a, **k):
        n["city"] += 1
        return build(*a, **k)

    monkeypatch.setattr(routing, "route_in_city", counted_route)
    monkeypatch.setattr(world_mod, "route_in_city", counted_route)
    monkeypatch.setattr(world_mod, "city_from_spec", counted_city)
    return n


def test_run_setup_builds_one_city_and_plans_one_route(counts):
    s = load_scenario(ROUTE, ["montecarlo.runs=1"])
    assert s.duration_unset  # the default duration comes from the route
    world = check_scenario(s, str(ROUTE.parent))
    model = build_point_model(world.scenario, str(ROUTE.parent), world=world)
    assert counts == {"route": 1, "city": 1}
    # the duration is the route's flight time floored to the recording grid
    rec = s.output.record_every_steps * s.montecarlo.dt_s
    t_route = world.route.route.duration_s()
    assert world.scenario.montecarlo.duration_s <= t_route
    assert t_route - world.scenario.montecarlo.duration_s < rec
    assert model.n_steps == world.scenario.n_steps


def test_world_route_equals_a_fresh_plan_with_the_flown_distance(counts):
    """The route planned once without a duration (the default one never flies past the end)
    is the route ``checked_route`` plans with the flown distance: same samples, same margin."""
    s = load_scenario(ROUTE, ["montecarlo.runs=1"])
    world = world_mod.prepare(s, str(ROUTE.parent))
    params = aircraft(s.vehicle.params, **s.vehicle.overrides)
    again = routing.checked_route(world.scenario, params, city=world.city)
    assert again.min_clearance_m == world.route.min_clearance_m
    assert again.route.length_m == world.route.route.length_m
    a, b = again.route.sample(1.0), world.route.route.sample(1.0)
    assert a.shape == b.shape and (a == b).all()


def test_a_study_builds_each_city_and_route_once(counts, tmp_path):
    """``sweeps.study`` checks every point through one ``WorldCache``: a study whose points
    differ only in what neither the city nor the route reads (here the filter and a sensor's
    rate) builds one city and plans one route; a point that changes the route (the bank
    limit, hence the turns' radius) plans its own. Each point's scenario is the one it gets without the cache."""
    from urbannav.sweeps import load_study

    p = tmp_path / "study.toml"
    p.write_text(
        f'name = "worlds"\nbase = "{ROUTE.as_posix()}"\nruns = 1\n'
        '[[axes]]\nname = "filter"\npath = "filter.kind"\nvalues = ["ekf", "ukf"]\n'
        '[[axes]]\nname = "ads"\npath = "sensors.ads.rate_hz"\nvalues = [50.0, 25.0]\n'
    )
    st = load_study(p)
    assert len(st.points) == 4
    assert counts == {"route": 1, "city": 1}
    for pt in st.points:  # the same scenario as a check without the cache
        sets = [
            f"filter.kind={pt.scenario.filter.kind}",
            f"sensors.ads.rate_hz={pt.scenario.sensors['ads'].rate_hz}",
            "montecarlo.runs=1",
        ]
        alone = check_scenario(load_scenario(ROUTE, sets), str(ROUTE.parent)).scenario
        assert alone.model_dump() == pt.scenario.model_dump()
    counts.update(route=0, city=0)
    p.write_text(
        f'name = "worlds"\nbase = "{ROUTE.as_posix()}"\nruns = 1\n'
        'set = ["montecarlo.duration_s=20"]\n'
        '[[axes]]\nname = "bank"\npath = "guidance.bank_max_deg"\nvalues = [40.0, 50.0]\n'
    )
    st = load_study(p)
    assert counts == {"route": 2, "city": 1}  # same distance flown, another turn radius
    r = [check_scenario(pt.scenario, str(ROUTE.parent)).route for pt in st.points]
    assert not np.array_equal(r[0].polyline, r[1].polyline) or r[0].route != r[1].route
