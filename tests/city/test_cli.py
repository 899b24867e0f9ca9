"""``urbannav city`` verbs through the console entry point."""

import json

import pytest

from urbannav.cli.main import main


def run(capsys, *argv):
    with pytest.raises(SystemExit) as ex:
        main(list(argv))
        raise SystemExit(0)
    out = capsys.readouterr()
    return ex.value.code or 0, out.out, out.err


def test_classify_paper_points(capsys):
    code, out, _ = run(capsys, "city", "classify", "high-canyon", "100", "0", "75")
    assert code == 0 and out.strip() == "ALT-2 SL-1"
    code, out, _ = run(capsys, "city", "classify", "low-canyon", "100", "0", "50", "--json")
    d = json.loads(out)
    assert code == 0 and d["alt"] == 3 and d["sl"] == 1 and d["shortest_m"] > 50


def test_info_json(capsys):
    code, out, _ = run(capsys, "city", "info", "realistic", "--json")
    d = json.loads(out)
    assert code == 0
    assert (
        d["sky_bridges"] == 3 and d["antennas"] == 3 and d["buildings"] > 100 and d["blocks"] > 20
    )
    assert d["height_m"]["max"] >= d["height_m"]["min"] > 0
    assert d["extent_m"]["x_N"][0] < 5 < 605 < d["extent_m"]["x_N"][1]


def test_scenario_toml_and_render(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    sc.write_text(
        '[city]\ngenerator = "canyon"\nn_blocks = 2\nheight_min_m = 60.0\nheight_max_m = 70.0\n'
    )
    code, out, _ = run(capsys, "city", "classify", str(sc), "50", "0", "65")
    assert code == 0 and out.strip() == "ALT-2 SL-1"
    png = tmp_path / "c.png"
    code, _, _ = run(
        capsys, "city", "render", str(sc), "-o", str(png), "--path", "sinusoid-up:65:5"
    )
    assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv",
    [
        ("city", "classify", "atlantis", "0", "0", "0"),
        ("city", "info", "missing.toml"),
        ("city", "render", "open", "-o", "x.png", "--path", "zigzag:3"),
        ("city", "render", "open", "-o", "no/such/dir/x.png"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
