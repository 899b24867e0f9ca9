"""Street routes: shortest paths on the street network, smoothing within the street, and the
checks against the street corridor and the building prisms (independently of the planner).

Stated clearance: the shipped realistic-city example route keeps >= clearance_m = 2 m from
every building prism (measured 2.7 m) and stays in the corridor.
"""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from urbannav.city import routing
from urbannav.city import streets as st
from urbannav.city.generate import preset
from urbannav.city.model import Block, Building, make_city
from urbannav.city.model import box as mbox
from urbannav.cli.main import main
from urbannav.config import load_scenario, scenario_from_dict
from urbannav.errors import InputError
from urbannav.vehicle.params import aircraft

EXAMPLE = "scenarios/examples/realistic_route.toml"


@pytest.fixture(scope="module")
def realistic():
    return preset("realistic")


@pytest.fixture(scope="module")
def ac():
    return aircraft()


def guidance(**kw):
    g = {"profile": "route", "alt_m": 50.0, "airspeed_mps": 30.0, "bank_max_deg": 50.0, **kw}
    # an explicit duration: the tests plan the route themselves (route_in_city)
    sc = {"city": {"preset": "realistic"}, "guidance": g, "montecarlo": {"duration_s": 10.0}}
    return scenario_from_dict(sc).guidance


def independent_corridor(city):
    """The corridor rebuilt from the raw arrays: street rectangles, plus open land (the
    city's box, 50 m margin, minus the built blocks' rectangles)."""
    rects = []
    for p0, p1, w in zip(city.street_p0[city.street_mask], city.street_p1[city.street_mask],
                         city.street_width_m[city.street_mask], strict=True):  # fmt: skip
        t = (p1 - p0) / np.linalg.norm(p1 - p0)
        n = np.array([-t[1], t[0]]) * w / 2
        rects.append(Polygon([p0 - n, p1 - n, p1 + n, p0 + n]))
    streets = shapely.union_all(rects)
    n0, e0, n1, e1 = streets.bounds
    blocks = shapely.union_all([Polygon(c) for c in city.block_corners[city.block_mask]])
    return streets.union(box(n0 - 50, e0 - 50, n1 + 50, e1 + 50).difference(blocks))


def prism_distance(city, pts):
    """3D distance (k,) of points (k, 3) to the nearest building prism, by brute force."""
    geo = shapely.points(pts[:, 0], pts[:, 1])
    best = np.full(len(pts), np.inf)
    for i in np.flatnonzero(city.bldg_mask):
        poly = Polygon(city.bldg_vertices[i, : city.bldg_nvert[i]])
        dxy = shapely.distance(geo, poly)
        dh = np.maximum(pts[:, 2] - city.bldg_height_m[i], 0.0)
        best = np.minimum(best, np.hypot(dxy, dh))
    return best


def test_network_of_generated_city(realistic):
    net = st.network_from_streets(realistic)
    # 5 north-south streets x 6 cross streets: 30 crossings, plus the street ends
    assert len(net.nodes) >= 30
    g = net.graph()
    import networkx as nx

    assert nx.is_connected(g)
    assert shapely.contains_xy(net.corridor, 500.0, 0.0)  # an intersection
    assert not shapely.contains_xy(net.corridor, 100.0, 20.0)  # inside a built block


def test_example_route_stays_in_corridor_and_clear(realistic, ac):
    sc = load_scenario(EXAMPLE)
    cr = routing.route_in_city(sc.guidance, realistic, ac)
    pts = cr.route.sample(0.25)
    corridor = independent_corridor(realistic)
    assert np.all(shapely.contains_xy(corridor, pts[:, 0], pts[:, 1]))
    d = prism_distance(realistic, pts)
    assert d.min() >= sc.guidance.clearance_m
    assert d.min() == pytest.approx(cr.min_clearance_m, abs=0.05)
    # it follows the streets: north on the main street (x_E = 0, 20 m wide; the leg leans
    # towards the outside of the coming turn), then east along the cross street x_N = 670
    assert np.max(np.abs(pts[pts[:, 0] < 500, 1])) < 10.0 - 2.0
    assert abs(pts[0, 1]) < 1e-9 and np.max(np.abs(pts[pts[:, 1] > 150, 0] - 670.0)) < 8.0
    fil = [p.fillet for p in cr.route.path.pieces if p.kind == "fillet"]
    assert len(fil) == 1 and abs(math.degrees(fil[0].delta_rad)) == pytest.approx(91.7, abs=1)
    R_min = 30.0**2 / (9.81 * math.tan(math.radians(50.0)))
    assert fil[0].radius_m >= R_min


def test_turn_with_no_room(realistic, ac):
    g = guidance(route={"from": [5.0, 0.0], "via": [[500.0, 80.0]], "to": [800.0, 160.0]})
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, realistic, ac)
    assert ex.value.field == "guidance.route.segment[0]"
    assert "no room for a fillet" in ex.value.message and "x_N = 500" in ex.value.message


def test_route_through_a_building(realistic, ac):
    g = guidance(waypoints=[[5.0, 0.0], [300.0, 20.0]])  # across the block east of x_E = 10
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, realistic, ac)
    assert ex.value.field == "guidance.waypoints.segment[0]"
    assert "from building" in ex.value.message and "leg 0" in ex.value.message


def test_point_off_the_streets_and_outside(realistic, ac):
    g = guidance(route={"from": [5.0, 0.0], "via": [[100.0, 20.0]], "to": [800.0, 0.0]})
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, realistic, ac)
    assert ex.value.field == "guidance.route.via[0]" and "street corridor" in ex.value.message
    g = guidance(waypoints=[[5.0, 0.0], [5000.0, 0.0]])
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, realistic, ac)
    assert ex.value.field == "guidance.waypoints[1]" and "outside the city" in ex.value.message


def test_unreachable_destination(ac):
    bl = [Building(mbox(0, 100, 15, 35), 40.0)]
    city = make_city(
        bl, [Block(mbox(0, 100, 15, 35))],
        streets=[((0.0, 0.0), (300.0, 0.0), 20.0), ((0.0, 50.0), (300.0, 50.0), 20.0)],
    )  # fmt: skip
    g = guidance(route={"from": [10.0, 0.0], "to": [200.0, 50.0]})
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, city, ac)
    assert ex.value.field == "guidance.route.to" and "cannot be reached" in ex.value.message


def test_nan_and_latlon_in_generated_city(realistic, ac):
    with pytest.raises(InputError) as ex:
        scenario_from_dict(
            {
                "city": {"preset": "realistic"},
                "guidance": {"profile": "route", "alt_m": 50, "waypoints": [[5, float("nan")], [9, 0]]},
            }
        )  # fmt: skip
    assert ex.value.field.startswith("guidance.waypoints")
    g = guidance(route={"from": {"lat": 60.17, "lon": 24.94}, "to": [800.0, 0.0]})
    with pytest.raises(InputError) as ex:
        routing.route_in_city(g, realistic, ac)
    assert ex.value.field == "guidance.route.from" and "geodetic origin" in ex.value.message


def run_cli(capsys, *argv):
    with pytest.raises(SystemExit) as ex:
        main(list(argv))
        raise SystemExit(0)
    out = capsys.readouterr()
    return ex.value.code or 0, out.out, out.err


def test_cli_run_exits_2_and_writes_nothing(tmp_path, capsys):
    text = (
        open(EXAMPLE)
        .read()
        .replace(
            "route = { from = [5.0, 0.0], via = [[670.0, 80.0]], to = [670.0, 165.0] }",
            "route = { from = [5.0, 0.0], via = [[500.0, 80.0]], to = [800.0, 160.0] }",
        )
    )
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "res"
    code, o, e = run_cli(capsys, "run", str(bad), "-o", str(out), "--runs", "2")
    # one line: the route is checked before the progress bar is drawn
    assert code == 2
    assert (o + e).strip().count("\n") == 0, o + e
    assert (o + e).startswith("error:") and "guidance.route.segment[0]" in (o + e)
    assert not out.exists() and not (tmp_path / ".res.partial").exists()
    # `validate` plans the route too: same line, exit 2
    code, o, e = run_cli(capsys, "validate", str(bad))
    assert code == 2 and "guidance.route.segment[0]" in (o + e)


def test_route_duration_from_route_length(tmp_path):
    """Without montecarlo.duration_s a route flies its length at its airspeed, floored to the
    recording grid: 774.1 m / 30 m/s = 25.80 s -> 25.8 s (record every 0.1 s)."""
    from urbannav.city.routing import route_duration_s
    from urbannav.config import load_scenario
    from urbannav.sim.world import build_city, resolve

    nodur = tmp_path / "nodur.toml"
    good = open(EXAMPLE).read().splitlines()
    nodur.write_text("\n".join(ln for ln in good if not ln.startswith("duration_s")))
    raw = load_scenario(nodur)  # validation builds no city: the duration is left to set-up
    assert raw.duration_unset and raw.montecarlo.duration_s is None
    s = resolve(raw)
    t_route = route_duration_s(s, build_city(s))
    assert t_route == pytest.approx(774.1 / 30.0, abs=0.05)
    rec = s.output.record_every_steps * s.montecarlo.dt_s
    assert s.montecarlo.duration_s == pytest.approx(np.floor(t_route / rec) * rec, abs=1e-9)
    assert s.montecarlo.duration_s <= t_route and s.n_steps % s.output.record_every_steps == 0
    # a coarser recording grid floors further; an explicit duration is kept
    s2 = resolve(load_scenario(nodur, ["output.record_every_steps=100"]))
    assert s2.montecarlo.duration_s == pytest.approx(np.floor(t_route), abs=1e-9)
    s3 = load_scenario(nodur, ["montecarlo.duration_s=10.0"])
    assert not s3.duration_unset and resolve(s3) is s3 and s3.montecarlo.duration_s == 10.0


def test_cli_render_route(tmp_path, capsys):
    png = tmp_path / "r.png"
    code, _, _ = run_cli(capsys, "city", "render", "realistic", "-o", str(png), "--path",
                         f"route:{EXAMPLE}")  # fmt: skip
    assert code == 0 and png.stat().st_size > 10_000


def test_route_path_matches_plan(realistic, ac):
    from urbannav.report.paths import path_from_spec

    p = path_from_spec(f"route:{EXAMPLE}")
    assert p.shape[1] == 3 and np.allclose(p[0], [5.0, 0.0, 50.0])
    assert LineString(p[:, :2]).length == pytest.approx(774.1, abs=1.0)
