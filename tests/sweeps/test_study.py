"""Study files: expansion into points, and validation before anything runs (exit 2, point named)."""

import pytest
from sweeps_testkit import BASE, study_text

from urbannav.cli.main import main
from urbannav.errors import InputError
from urbannav.sweeps import load_study


def _exit(argv, capsys):
    with pytest.raises(SystemExit) as ex:
        main(argv)
    return ex.value.code, capsys.readouterr().err


def test_points_are_the_product_of_axes_and_zip_inside_one(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(
        study_text(
            extra="""
[[axes]]
name = "kind"
path = "filter.kind"
values = ["ekf", "enkf"]
"""
        )
    )
    st = load_study(p)
    assert st.shape == (2, 1, 2)
    assert len(st.points) == 4
    # first axis slowest (C order)
    assert [pt.index for pt in st.points] == [(0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 0, 1)]
    last = st.points[-1].scenario
    assert last.filter.process_noise == 1e-3 and last.filter.kind == "enkf"
    # the paired (zip) axis sets all its fields together
    lte = last.sensors["lte"]
    assert (lte.rate_hz, lte.delay_s, lte.phase_s) == (0.25, 4.0, 0.2)
    # study-wide settings reach every point
    assert all(pt.scenario.montecarlo.runs == 6 for pt in st.points)
    assert all(pt.scenario.montecarlo.duration_s == 0.5 for pt in st.points)
    assert st.points[0].labels == {"q": 1e-4, "lte": "paper", "kind": "ekf"}


def test_base_axis_swaps_the_scenario_file(tmp_path):
    other = BASE.parent / "test3.toml"
    p = tmp_path / "s.toml"
    p.write_text(
        study_text(
            extra=f"""
[[axes]]
name = "env"
path = "base"
values = ["{BASE}", "{other}"]
labels = ["low", "high"]
"""
        )
    )
    st = load_study(p)
    presets = {pt.labels["env"]: pt.scenario.city.preset for pt in st.points}
    assert presets == {"low": "low-canyon", "high": "high-canyon"}
    assert "gps" in st.points[1].scenario.sensors and "gps" not in st.points[0].scenario.sensors


BAD = {
    # a field path that the schema does not have
    "unknown_field": (
        '[[axes]]\nname = "x"\npath = "filter.colour"\nvalues = [1, 2]\n',
        ["point (", "x=1", "filter.colour"],
    ),
    # a sensor the base scenario does not have
    "unknown_sensor": (
        '[[axes]]\nname = "x"\npath = "sensors.radar.rate_hz"\nvalues = [1.0]\n',
        ["point (", "sensors.radar"],
    ),
    # one value makes one point invalid: 0.3 Hz is not a whole number of 0.01 s steps
    "one_bad_value": (
        '[[axes]]\nname = "ads_rate"\npath = "sensors.ads.rate_hz"\nvalues = [50.0, 30.0]\n',
        ["ads_rate=30.0", "sensors.ads.rate_hz"],
    ),
    "bad_type": (
        '[[axes]]\nname = "k"\npath = "filter.kind"\nvalues = ["ekf", "pf"]\n',
        ["k=pf", "filter.kind"],
    ),
    "repeated_values": (
        '[[axes]]\nname = "k"\npath = "filter.kind"\nvalues = ["ekf", "ekf"]\n',
        ["axes[2] (k)", "repeat"],
    ),
    "path_and_paths": (
        '[[axes]]\nname = "k"\npath = "filter.kind"\npaths = ["a"]\nvalues = [["ekf"]]\n',
        ["axes[2] (k)", "exactly one"],
    ),
    "zip_row_length": (
        '[[axes]]\nname = "k"\npaths = ["filter.kind", "filter.particles"]\nvalues = [["ekf"]]\n',
        ["axes[2] (k)", "values[0]"],
    ),
    "missing_base_file": (
        '[[axes]]\nname = "env"\npath = "base"\nvalues = ["nowhere.toml"]\n',
        ["axes (env).values", "not found"],
    ),
    "reserved_name": (
        '[[axes]]\nname = "run"\npath = "filter.kind"\nvalues = ["ekf"]\n',
        ["axes[2] (run)", "reserved"],
    ),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_study_exits_2_naming_point_and_field(name, tmp_path, capsys):
    extra, needles = BAD[name]
    p = tmp_path / "bad.toml"
    p.write_text(study_text(extra=extra))
    out = tmp_path / "out"
    code, err = _exit(["sweep", str(p), "-o", str(out)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {p}: ")
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()  # nothing ran


def test_bad_top_level_and_missing_file(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(study_text().replace("runs = 6", "runs = 0"))
    with pytest.raises(InputError, match="greater than or equal to 1") as ex:
        load_study(p)
    assert ex.value.field == "runs"
    code, err = _exit(["sweep", str(tmp_path / "none.toml"), "-o", str(tmp_path / "o")], capsys)
    assert code == 2 and "no such file" in err and len(err.strip().splitlines()) == 1


def test_check_validates_without_running(tiny_study, tmp_path, capsys):
    out = tmp_path / "o"
    try:
        main(["sweep", str(tiny_study), "-o", str(out), "--check"])
    except SystemExit as ex:  # pragma: no cover - typer may exit 0
        assert ex.code in (0, None)
    assert "2 points" in capsys.readouterr().err
    assert not out.exists()


def test_check_needs_no_output_folder(tiny_study, tmp_path, capsys, monkeypatch):
    """``--check`` validates every point and runs nothing, so it needs no ``-o`` (issue 29);
    without ``--check`` a missing ``-o`` is one line, exit 2, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    try:
        main(["sweep", str(tiny_study), "--check"])
    except SystemExit as ex:  # pragma: no cover - typer may exit 0
        assert ex.code in (0, None)
    assert "2 points" in capsys.readouterr().err
    code, err = _exit(["sweep", str(tiny_study)], capsys)
    assert code == 2 and "-o" in err and len(err.strip().splitlines()) == 1, err
    assert sorted(tmp_path.iterdir()) == [tiny_study]  # nothing written beside the study
