"""WGS-84 frames against pyproj, GPS time against known week boundaries, origin/epoch input."""

import numpy as np
import pytest
from pyproj import Transformer

from urbannav.errors import InputError
from urbannav.gnss import frames


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(0)
    n = 200
    lat = rng.uniform(-89.9, 89.9, n)
    lon = rng.uniform(-180, 180, n)
    h = np.concatenate([rng.uniform(-500, 9000, n // 2), rng.uniform(1e5, 3e7, n - n // 2)])
    return lat, lon, h


def test_geodetic_ecef_against_pyproj(points):
    lat, lon, h = points
    tr = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    ref = np.stack(tr.transform(lon, lat, h), -1)
    got = np.asarray(frames.geodetic_to_ecef(lat, lon, h))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6)
    lat2, lon2, h2 = (np.asarray(v) for v in frames.ecef_to_geodetic(ref))
    rlon, rlat, rh = tr.transform(*ref.T, direction="INVERSE")
    np.testing.assert_allclose(lat2, rlat, atol=1e-10)
    np.testing.assert_allclose(lon2, rlon, atol=1e-10)
    np.testing.assert_allclose(h2, rh, atol=1e-5)
    np.testing.assert_allclose(h2, h, atol=1e-5)


def test_local_frame_against_pyproj_topocentric():
    org = frames.Origin(60.1716, 24.9443, 20.0)
    pipe = Transformer.from_pipeline(
        f"+proj=topocentric +ellps=WGS84 +lat_0={org.lat_deg} +lon_0={org.lon_deg} +h_0={org.h_m}"
    )
    rng = np.random.default_rng(1)
    lat = org.lat_deg + rng.uniform(-0.5, 0.5, 50)
    lon = org.lon_deg + rng.uniform(-0.5, 0.5, 50)
    h = rng.uniform(0, 2e7, 50)
    xyz = np.asarray(frames.geodetic_to_ecef(lat, lon, h))
    e, n, u = pipe.transform(*xyz.T)
    loc = np.asarray(frames.ecef_to_local(xyz, org))
    np.testing.assert_allclose(loc, np.stack([n, e, u], -1), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(frames.local_to_ecef(loc, org)), xyz, atol=1e-6)
    np.testing.assert_allclose(np.asarray(frames.local_to_enu(loc)), np.stack([e, n, u], -1),
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(np.asarray(frames.local_to_ned(loc))[:, 2], -u, atol=1e-6)


def test_gps_time_week_boundaries_and_leap_seconds():
    # GPS week 2048 (the second rollover) began 2019-04-07T00:00:00 GPS = 23:59:42 UTC the day before
    assert frames.utc_to_gps_seconds("2019-04-06T23:59:42Z") == 2048 * 604800
    assert frames.gps_week_tow(2048 * 604800 + 10.5) == (2048, 10.5)
    assert frames.utc_to_gps_seconds("1980-01-06T00:00:00") == 0.0
    assert frames.gps_minus_utc_s(frames.parse_epoch("2016-12-31T23:59:59Z")) == 17
    assert frames.gps_minus_utc_s(frames.parse_epoch("2017-01-01T00:00:00Z")) == 18
    # a time zone offset is honoured
    assert frames.utc_to_gps_seconds("2024-06-01T14:00:00+02:00") == frames.utc_to_gps_seconds(
        "2024-06-01T12:00:00Z"
    )


@pytest.mark.parametrize("bad", ["1979-12-31T00:00:00Z", "2100-01-02T00:00:00Z", "yesterday"])
def test_epoch_out_of_range_or_malformed(bad):
    with pytest.raises(InputError) as ei:
        frames.parse_epoch(bad, field="scenario.epoch", file="s.toml")
    assert ei.value.field == "scenario.epoch" and ei.value.file == "s.toml"


@pytest.mark.parametrize(
    "origin, field",
    [((95.0, 0.0, 0.0), "origin.lat_deg"), ((0.0, 400.0), "origin.lon_deg"),
     ((10.0, 10.0, float("nan")), "origin.h_m"), ((float("nan"), 0.0), "origin.lat_deg"),
     ((1.0,), "origin")],
)  # fmt: skip
def test_origin_out_of_range(origin, field):
    with pytest.raises(InputError) as ei:
        frames.check_origin(origin, file="city.toml")
    assert ei.value.field == field and ei.value.file == "city.toml"


def test_city_origin_loaded_vs_generated():
    from urbannav.city import generate

    c = generate.preset("high-canyon")
    assert frames.city_origin(c) == frames.DEFAULT_ORIGIN
    c2 = c._replace(origin_lonlat=np.array([24.9, 60.2]))
    assert frames.city_origin(c2, h_m=20.0) == frames.Origin(60.2, 24.9, 20.0)
