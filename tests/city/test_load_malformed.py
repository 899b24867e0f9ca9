"""Malformed building data through the real command line (issue 18, item 4).

Each bad GeoJSON, NYC or OSM file must give exit status 2 and exactly one line on stderr,
``error: FILE: field: what (got VALUE)``, naming the file; no traceback, no warning, and nothing
written. ``urbannav city render DATA -o out.png`` is the cheapest command that loads a city and
would write a file; NYC data is reached through a scenario's ``[city]`` table.
"""

import json
import struct
import subprocess
import sys
import warnings
import zlib
from pathlib import Path

import pytest

from urbannav.cli.main import main

LON0, LAT0 = 24.94, 60.17
SQUARE = [[LON0, LAT0], [LON0 + 2e-4, LAT0], [LON0 + 2e-4, LAT0 + 1e-4], [LON0, LAT0 + 1e-4]]


def ring(points=SQUARE):
    return [*points, points[0]]


def feature(geometry=None, properties=None):
    geometry = {"type": "Polygon", "coordinates": [ring()]} if geometry is None else geometry
    return {"type": "Feature", "properties": properties or {"height": 12}, "geometry": geometry}


def collection(*feats):
    return {"type": "FeatureCollection", "features": list(feats)}


def _cli(argv, capsys):
    """Run ``urbannav ARGV`` in this process: (exit status, stdout, stderr, warnings)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(SystemExit) as ex:
            main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return ex.value.code, out, err, [str(w.message) for w in caught]


def assert_one_line_error(tmp_path, capsys, data, bad_file, *expect, target=None):
    """``city render DATA -o out.png`` fails with exit 2 and one line naming ``bad_file``."""
    before = sorted(p.name for p in tmp_path.iterdir())
    png = tmp_path / "out.png"
    code, out, err, warned = _cli(["city", "render", target or data, "-o", png], capsys)
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {bad_file}: "), lines[0]
    for e in expect:
        assert e in lines[0], lines[0]
    assert "Traceback" not in err and "internal error" not in err
    assert warned == []  # a warning would be a second line on a real terminal
    assert not png.exists() and sorted(p.name for p in tmp_path.iterdir()) == before
    return lines[0]


# --------------------------------------------------------------------------- GeoJSON
def _geojson(tmp_path, content, name="b.geojson"):
    p = tmp_path / name
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    return p


GEOJSON_CASES = {
    "top level a list": ("[1, 2]", "top level must be", "(got [1, 2])"),
    "top level null": ("null", "top level must be", "(got None)"),
    "features null": (
        '{"type": "FeatureCollection", "features": null}',
        "features: must be a list",
    ),
    "features an object": (
        {"type": "FeatureCollection", "features": {"a": 1}},
        "features: must be a list",
    ),
    "feature a number": (collection(1), "features[0]: must be a Feature object (got 1)"),
    "properties a string": (
        collection(feature(), {**feature(), "properties": "tall"}),
        "features[1].properties: must be an object or null (got 'tall')",
    ),
    "properties a string (single feature)": (
        {**feature(), "properties": "tall"},
        "error: {file}: properties: must be an object or null",
    ),
    "geometry a string": (
        collection({**feature(), "geometry": "square"}),
        "features[0].geometry: must be a geometry object or null",
    ),
    "coordinates not numbers": (
        collection(feature({"type": "Polygon", "coordinates": [ring([["a", LAT0], *SQUARE[1:]])]})),
        "features[0].geometry.coordinates[0][0]: coordinates must be finite numbers",
        "(got ['a', 60.17])",
    ),
    "coordinate a bool": (
        collection(
            feature({"type": "Polygon", "coordinates": [ring([[True, LAT0], *SQUARE[1:]])]})
        ),
        "coordinates[0][0]: coordinates must be finite numbers",
    ),
    "coordinate NaN": (
        '{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": '
        "[[[NaN, 60.17], [24.9402, 60.17], [24.9402, 60.1701], [24.94, 60.17]]]}}",
        "geometry.coordinates[0][0]: coordinates must be finite numbers",
    ),
    "coordinate beyond float range": (
        '{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": '
        f"[[[1{'0' * 400}, 60.17], [24.9402, 60.17], [24.9402, 60.1701], [24.94, 60.17]]]}}}}",
        "geometry.coordinates[0][0]: coordinates must be finite numbers",
    ),
    "coordinates null": (
        collection(feature({"type": "Polygon", "coordinates": None})),
        "features[0].geometry.coordinates: must be a non-empty list of rings",
    ),
    "ring too short": (
        collection(feature({"type": "Polygon", "coordinates": [[[LON0, LAT0], [LON0, LAT0]]]})),
        "features[0].geometry.coordinates[0]: a ring needs at least 4 positions",
    ),
    "position a number": (
        collection(feature({"type": "Polygon", "coordinates": [[1, 2, 3, 4]]})),
        "features[0].geometry.coordinates[0][0]: must be a [lon, lat] position (got 1)",
    ),
    "multipolygon empty": (
        collection(feature({"type": "MultiPolygon", "coordinates": []})),
        "features[0].geometry.coordinates: must be a list of polygons",
    ),
    "multipolygon ring bad": (
        collection(feature({"type": "MultiPolygon", "coordinates": [[ring()], [[[LON0, "x"]]]]})),
        "features[0].geometry.coordinates[1][0]: a ring needs at least 4 positions",
    ),
    "projected coordinates": (
        collection(
            feature(
                {
                    "type": "Polygon",
                    "coordinates": [ring([[988000, 212000], [988040, 212000], [988040, 212040]])],
                }
            )
        ),
        "coordinates[0][0]: not longitude/latitude",
    ),
    "not JSON": ("{not json", "not valid JSON"),
    "nested too deeply": ("[" * 100_000 + "]" * 100_000, "not valid JSON"),
    "no footprints": (collection(), "no building footprints found"),
    "only points": (
        collection(feature({"type": "Point", "coordinates": [LON0, LAT0]})),
        "no building footprints found",
    ),
    "degenerate polygon": (
        collection(feature({"type": "Polygon", "coordinates": [ring([SQUARE[0]] * 3)]})),
        "no polygon footprint of at least 1 m^2",
    ),
}


@pytest.mark.parametrize("case", GEOJSON_CASES)
def test_malformed_geojson(case, tmp_path, capsys):
    content, *expect = GEOJSON_CASES[case]
    p = _geojson(tmp_path, content)
    expect = [e.format(file=p) for e in expect]
    assert_one_line_error(tmp_path, capsys, p, p, *expect)


def test_undecodable_geojson(tmp_path, capsys):
    p = tmp_path / "b.geojson"
    p.write_bytes(b"\xff\xfe\x00garbage")
    assert_one_line_error(tmp_path, capsys, p, p, "not valid JSON")


def test_valid_geojson_loads_through_the_same_command(tmp_path, capsys):
    """The control: the command and files above, made valid, load (so the errors are the data's).
    A feature with null properties and one with null geometry are accepted (RFC 7946)."""
    east = [[x + 4e-4, y] for x, y in SQUARE]
    p = _geojson(
        tmp_path,
        collection(
            feature(),
            {**feature({"type": "Polygon", "coordinates": [ring(east)]}), "properties": None},
            {"type": "Feature", "properties": {"height": 3}, "geometry": None},
        ),
    )
    code, out, err, _ = _cli(["city", "info", p, "--json"], capsys)
    assert code == 0, err
    info = json.loads(out)
    assert info["buildings"] == 2 and info["height_m"]["max"] == 12.0
    assert info["height_m"]["min"] == 10.0  # the default height for null properties


# --------------------------------------------------------------------------- NYC (scenario)
def _nyc_scenario(tmp_path, data_name):
    s = tmp_path / "nyc.toml"
    s.write_text(f'[city]\nloader = "nyc"\npath = "{data_name}"\n')
    return s


def _nyc_frame(crs="EPSG:4326", column="heightroof"):
    import geopandas as gpd
    from shapely.geometry import Polygon

    if crs == "EPSG:4326":
        x0, y0, d = -73.98, 40.75, 4e-4
    else:  # New York Long Island State Plane, US feet
        x0, y0, d = 988000.0, 212000.0, 120.0
    sq = Polygon([(x0, y0), (x0 + d, y0), (x0 + d, y0 + d), (x0, y0 + d)])
    return gpd.GeoDataFrame({column: [100.0], "bin": [1]}, geometry=[sq], crs=crs)


def test_nyc_missing_height_column(tmp_path, capsys):
    data = tmp_path / "fp.geojson"
    _nyc_frame(column="roof").to_file(data, driver="GeoJSON")
    s = _nyc_scenario(tmp_path, data.name)
    line = assert_one_line_error(tmp_path, capsys, s, data, "no HEIGHT_ROOF/heightroof column")
    assert "'roof'" in line  # the columns it has


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (b"\x00\x01 garbage \xff" * 20, "cannot read footprints"),
        (b"", "cannot read footprints"),
        (b'{"type": "FeatureCollection", "features": [1]}', "no building footprints found"),
    ],
    ids=["garbage", "empty", "no-usable-feature"],
)
def test_nyc_unreadable_file(content, expect, tmp_path, capsys):
    data = tmp_path / "fp.geojson"
    data.write_bytes(content)
    assert_one_line_error(tmp_path, capsys, _nyc_scenario(tmp_path, data.name), data, expect)


def test_nyc_table_without_geometry(tmp_path, capsys):
    data = tmp_path / "fp.csv"
    data.write_text("bin,heightroof\n1,100\n")
    s = _nyc_scenario(tmp_path, data.name)
    assert_one_line_error(tmp_path, capsys, s, data, "no geometry (not a footprint file)")


def test_nyc_missing_file(tmp_path, capsys):
    s = _nyc_scenario(tmp_path, "nope.geojson")
    assert_one_line_error(tmp_path, capsys, s, tmp_path / "nope.geojson", "file not found")


def test_nyc_projected_without_crs(tmp_path, capsys):
    """A shapefile in EPSG:2263 whose .prj is missing: feet read as degrees."""
    data = tmp_path / "fp.shp"
    _nyc_frame(crs="EPSG:2263").to_file(data)
    (tmp_path / "fp.prj").unlink()
    s = _nyc_scenario(tmp_path, data.name)
    assert_one_line_error(
        tmp_path, capsys, s, data, "crs: no CRS declared", "not longitude/latitude", "988000.0"
    )


def test_nyc_projected_coordinates_in_geojson(tmp_path, capsys):
    """GeoJSON has no CRS member: projected numbers are taken as lon/lat and refused."""
    data = tmp_path / "fp.geojson"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "'crs' was not provided": the point
        frame = _nyc_frame(crs="EPSG:2263").set_crs(None, allow_override=True)
        frame.to_file(data, driver="GeoJSON")
    s = _nyc_scenario(tmp_path, data.name)
    assert_one_line_error(tmp_path, capsys, s, data, "coordinates are not longitude/latitude")


def test_nyc_declared_projected_crs_is_transformed(tmp_path, capsys):
    """The control: the same EPSG:2263 footprint with its CRS declared loads at the right place."""
    from pyproj import Transformer

    data = tmp_path / "fp.gpkg"
    _nyc_frame(crs="EPSG:2263").to_file(data)
    code, out, err, _ = _cli(["city", "info", _nyc_scenario(tmp_path, data.name), "--json"], capsys)
    assert code == 0, err
    info = json.loads(out)
    assert info["buildings"] == 1 and info["height_m"]["max"] == pytest.approx(100 * 0.3048)
    lon, lat = Transformer.from_crs("EPSG:2263", "EPSG:4326", always_xy=True).transform(
        988060.0, 212060.0
    )
    assert info["origin_lonlat"] == pytest.approx([lon, lat], abs=1e-6)
    side = info["extent_m"]["x_N"][1] - info["extent_m"]["x_N"][0]
    # 120 US ft; the state plane's grid north is ~0.3 deg off true north here
    assert side == pytest.approx(120 * 0.3048, rel=1e-2)


# --------------------------------------------------------------------------- OSM PBF
def write_pbf(path, nodes, ways):
    """A minimal OSM PBF (one header blob, one data blob: dense nodes and ways) written with
    pyrosm's own protobuf classes. ``nodes``: [(id, lon, lat)], ``ways``: [(id, refs, tags)]."""
    from pyrosm.proto.fileformat_pb2 import Blob, BlobHeader
    from pyrosm.proto.osmformat_pb2 import HeaderBlock, PrimitiveBlock

    def blob(kind, payload):
        b = Blob(raw_size=len(payload), zlib_data=zlib.compress(payload)).SerializeToString()
        h = BlobHeader(type=kind, datasize=len(b)).SerializeToString()
        return struct.pack(">I", len(h)) + h + b

    strings = [""]

    def sid(s):
        if s not in strings:
            strings.append(s)
        return strings.index(s)

    head = HeaderBlock()
    head.required_features.extend(["OsmSchema-V0.6", "DenseNodes"])
    block = PrimitiveBlock()
    dense = block.primitivegroup.add().dense
    last = (0, 0, 0)
    for i, lon, lat in nodes:  # delta coded, 1e-7 degree units (granularity 100 nanodegrees)
        cur = (i, round(lat * 1e7), round(lon * 1e7))
        dense.id.append(cur[0] - last[0])
        dense.lat.append(cur[1] - last[1])
        dense.lon.append(cur[2] - last[2])
        dense.keys_vals.append(0)
        last = cur
    group = block.primitivegroup.add()
    for wid, refs, tags in ways:
        w = group.ways.add(id=wid)
        for k, v in tags.items():
            w.keys.append(sid(k))
            w.vals.append(sid(v))
        prev = 0
        for r in refs:
            w.refs.append(r - prev)
            prev = r
    block.stringtable.s.extend(s.encode() for s in strings)
    path.write_bytes(
        blob("OSMHeader", head.SerializeToString()) + blob("OSMData", block.SerializeToString())
    )
    return path


NODES = [(k + 1, lon, lat) for k, (lon, lat) in enumerate(SQUARE)]


def test_osm_without_buildings(tmp_path, capsys):
    p = write_pbf(tmp_path / "roads.pbf", NODES, [(10, [1, 2, 3], {"highway": "residential"})])
    assert_one_line_error(tmp_path, capsys, p, p, "no buildings in the OSM file")


def test_osm_writer_control_with_a_building(tmp_path, capsys):
    """The control for the test above: the same writer with a building tag gives one building."""
    p = write_pbf(
        tmp_path / "one.pbf", NODES, [(10, [1, 2, 3, 4, 1], {"building": "yes", "height": "12"})]
    )
    code, out, err, _ = _cli(["city", "info", p, "--json"], capsys)
    assert code == 0, err
    info = json.loads(out)
    assert info["buildings"] == 1 and info["height_m"]["max"] == 12.0


@pytest.mark.parametrize("how", ["garbage", "truncated", "empty"])
def test_osm_unreadable(how, tmp_path, capsys):
    import pyrosm

    p = tmp_path / "bad.pbf"
    good = Path(pyrosm.get_data("test_pbf")).read_bytes()
    p.write_bytes({"garbage": b"\x13\x37" * 200, "truncated": good[:50_000], "empty": b""}[how])
    assert_one_line_error(tmp_path, capsys, p, p, "not a readable OSM PBF file")


def test_osm_without_buildings_on_a_real_terminal(tmp_path):
    """The installed command in a fresh interpreter: pyrosm's own warning must not reach stderr."""
    p = write_pbf(tmp_path / "roads.pbf", NODES, [(10, [1, 2, 3], {"highway": "residential"})])
    r = subprocess.run(
        [sys.executable, "-m", "urbannav.cli.main", "city", "render", p.name, "-o", "out.png"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == ["error: roads.pbf: no buildings in the OSM file"]
    assert not (tmp_path / "out.png").exists()
