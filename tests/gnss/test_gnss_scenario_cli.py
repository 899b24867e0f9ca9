"""Bad input of the GNSS / LTE-geometry scenario keys through ``urbannav run``: exit 2, one
line naming the file and the field, nothing written."""

import pytest

from urbannav.cli.main import main
from urbannav.gnss import almanac as al

BASE = """
name = "t"
[city]
preset = "high-canyon"
{city}
[guidance]
profile = "centreline"
alt_m = 50.0
[sensors.ahrs]
type = "ahrs"
[sensors.gnss]
type = "gnss"
{gnss}
{extra}
[montecarlo]
runs = 2
duration_s = 1.0
{mc}
"""


def run(capsys, *argv):
    with pytest.raises(SystemExit) as ex:
        main(list(argv))
        raise SystemExit(0)
    out = capsys.readouterr()
    return ex.value.code or 0, out.out, out.err


def write(tmp_path, city="", gnss="", extra="", mc=""):
    f = tmp_path / "s.toml"
    f.write_text(BASE.format(city=city, gnss=gnss, extra=extra, mc=mc))
    return f


@pytest.mark.parametrize(
    "parts, expect",
    [
        ({"mc": 'epoch = "1975-01-01T00:00:00Z"'}, "montecarlo.epoch"),
        ({"mc": 'epoch = "noon"'}, "montecarlo.epoch"),
        ({"city": "origin = [95.0, 10.0, 0.0]"}, "city.origin"),
        ({"city": "origin = [45.0, 10.0, 20000.0]"}, "city.origin"),
        ({"city": "origin = [45.0, nan, 0.0]"}, "city.origin"),
        ({"gnss": "mask_deg = nan"}, "sensors.gnss.mask_deg"),
        ({"gnss": "mask_deg = 95.0"}, "sensors.gnss.mask_deg"),
        ({"gnss": 'coupling = "very"'}, "sensors.gnss.coupling"),
        ({"gnss": 'constellations = ["glonass"]'}, "sensors.gnss.constellations"),
        ({"gnss": "noise = { pseudorange_a = -1.0 }"}, "pseudorange_a"),
        ({"gnss": "noise = { x_N = 1.0 }"}, "sensors.gnss.noise.x_N"),
        ({"gnss": 'almanac = "no-such-file.alm"'}, "sensors.gnss.almanac"),
        ({"gnss": 'towers = "city"'}, "sensors.gnss.towers"),
        (
            {"extra": '[sensors.lte]\ntype = "lte"\nnoise_model = "geometry"\n'
                      "towers = [[10.0, -20.0, 30.0], [300.0, 0.0, 30.0]]"},
            "sensors.lte.towers[0]",
        ),
        (
            {"extra": '[sensors.lte]\ntype = "lte"\nnoise_model = "geometry"\n'
                      "towers = [[300.0, 0.0, 30.0]]"},
            "sensors.lte.towers",
        ),
        ({"extra": '[sensors.lte]\ntype = "lte"\nnlos = "reflect"'}, "sensors.lte.nlos"),
    ],
)  # fmt: skip
def test_bad_gnss_input_exit_2_one_line_nothing_written(tmp_path, capsys, parts, expect):
    f = write(tmp_path, **parts)
    out = tmp_path / "out"
    code, _, err = run(capsys, "run", str(f), "-o", str(out))
    assert code == 2, err
    assert err.startswith("error:") and f"{f}" in err and expect in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_malformed_almanac_via_scenario_names_file_line_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.alm"
    bad.write_text(
        al.EXAMPLE_YUMA.read_text().replace(
            "Eccentricity:               0.0000000000E+00", "Eccentricity:               oops", 1
        )
    )
    f = write(tmp_path, gnss=f'almanac = "{bad}"')
    out = tmp_path / "out"
    code, _, err = run(capsys, "run", str(f), "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and not out.exists()
    assert f"error: {bad}: sensors.gnss.almanac: line 4: Eccentricity: not a number" in err
