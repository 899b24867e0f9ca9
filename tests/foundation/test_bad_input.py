"""A corpus of bad scenario files: each gives exit 2 and one line naming the field, no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from urbannav.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
GOOD = (ROOT / "scenarios" / "paper" / "test1.toml").read_text()

BASE = """
[city]
preset = "open"
[guidance]
alt_m = 100.0
"""

CORPUS = {
    "syntax_error": ("[city\npreset = 'open'", "TOML syntax error"),
    "unclosed_string": ('[city]\npreset = "open', "TOML syntax error"),
    "wrong_type_runs": (BASE + "[montecarlo]\nruns = 'many'\n", "montecarlo.runs"),
    "wrong_type_table": ("city = 3\n[guidance]\nalt_m = 1.0\n", "city"),
    "unknown_top_key": (BASE + "colour = 'red'\n", "colour: unknown key"),
    "unknown_nested_key": (BASE + "[filter]\nkinds = 'ekf'\n", "filter.kinds: unknown key"),
    "negative_rate": (BASE + "[sensors.g]\ntype = 'gps'\nrate_hz = -1.0\n", "sensors.g.rate_hz"),
    "zero_rate": (BASE + "[sensors.g]\ntype = 'gps'\nrate_hz = 0.0\n", "sensors.g.rate_hz"),
    "nan_alt": ("[city]\npreset = 'open'\n[guidance]\nalt_m = nan\n", "guidance.alt_m"),
    "inf_dt": (BASE + "[montecarlo]\ndt_s = inf\n", "montecarlo.dt_s"),
    "negative_delay": (BASE + "[sensors.g]\ntype = 'gps'\ndelay_s = -0.1\n", "sensors.g.delay_s"),
    "zero_runs": (BASE + "[montecarlo]\nruns = 0\n", "montecarlo.runs"),
    "one_particle": (BASE + "[filter]\nparticles = 1\n", "filter.particles"),
    "bad_kind": (BASE + "[filter]\nkind = 'pf'\n", "filter.kind"),
    "range_no_beacons": (BASE + "[sensors.r]\ntype = 'range'\n", "sensors.r.beacons"),
    "range_nan_beacon": (
        BASE + "[sensors.r]\ntype = 'range'\nbeacons = [[0.0, nan, 10.0]]\n",
        "sensors.r.beacons",
    ),
    "range_city_without_antennas": (
        BASE + "[sensors.r]\ntype = 'range'\nbeacons = 'city'\n",
        "sensors.r.beacons",
    ),
    "bad_ukf_alpha": (BASE + "[filter]\nkind = 'ukf'\nukf_alpha = 0.0\n", "filter.ukf_alpha"),
    "impossible_rate": (BASE + "[sensors.g]\ntype = 'gps'\nrate_hz = 3.0\n", "sensors.g.rate_hz"),
    "fraction_steps": (BASE + "[montecarlo]\nduration_s = 0.015\n", "montecarlo"),
    "no_city_source": ("[city]\n[guidance]\nalt_m = 1.0\n", "city"),
    "missing_guidance": ("[city]\npreset = 'open'\n", "guidance"),
    "empty_file": ("", "city"),
    "zero_gate": (BASE + "[sensors.g]\ntype = 'gps'\ngate_sigma = 0.0\n", "sensors.g.gate_sigma"),
    "gate_probability_one": (
        BASE + "[sensors.g]\ntype = 'gps'\ngate_probability = 1.0\n",
        "sensors.g.gate_probability",
    ),
    "two_gates": (
        BASE + "[sensors.g]\ntype = 'gps'\ngate_sigma = 5.0\ngate_probability = 0.01\n",
        "sensors.g.gate_probability",
    ),
}


def _run(argv, capsys):
    with pytest.raises(SystemExit) as ex:
        main(argv)
    cap = capsys.readouterr()
    return ex.value.code, cap.out, cap.err


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_bad_scenario_exits_2_with_one_line(name, tmp_path, capsys):
    text, needle = CORPUS[name]
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    code, _, err = _run(["validate", str(f)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {f}: ")
    assert needle in lines[0]
    assert "Traceback" not in err


def test_binary_garbage(tmp_path, capsys):
    f = tmp_path / "garbage.toml"
    f.write_bytes(bytes(range(256)) * 4)
    code, _, err = _run(["validate", str(f)], capsys)
    assert code == 2 and err.count("\n") == 1 and "UTF-8" in err


def test_missing_file_and_directory(tmp_path, capsys):
    code, _, err = _run(["validate", str(tmp_path / "nope.toml")], capsys)
    assert code == 2 and "no such file" in err and err.count("\n") == 1
    code, _, err = _run(["validate", str(tmp_path)], capsys)
    assert code == 2 and "directory" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("expr", "needle"),
    [
        ("montecarlo.runs=-3", "montecarlo.runs"),
        ("montecarlo.nothing=1", "montecarlo.nothing: unknown key"),
        ("nonsense", "--set"),
        ("=3", "--set"),
        ("montecarlo.runs.deeper=1", "montecarlo.runs"),
        ("filter.kind=42", "filter.kind"),
    ],
)
def test_bad_set(expr, needle, tmp_path, capsys):
    f = tmp_path / "good.toml"
    f.write_text(GOOD)
    code, _, err = _run(["validate", str(f), "--set", expr], capsys)
    assert code == 2 and needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_good_files_exit_0(capsys):
    files = sorted(str(p) for p in (ROOT / "scenarios" / "paper").glob("*.toml"))
    with pytest.raises(SystemExit) as ex:
        main(["validate", *files])
    assert ex.value.code in (0, None)


def test_console_script_exit_codes(tmp_path):
    """The real process: exit 2, one stderr line, no traceback; exit 0 on good files."""
    f = tmp_path / "bad.toml"
    f.write_text(BASE + "[montecarlo]\nruns = -1\n")
    cmd = [sys.executable, "-m", "urbannav.cli.main", "validate", str(f)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "montecarlo.runs" in p.stderr
    assert "Traceback" not in p.stderr
    good = [str(p) for p in sorted((ROOT / "scenarios" / "paper").glob("*.toml"))]
    p = subprocess.run(
        [sys.executable, "-m", "urbannav.cli.main", "validate", *good],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr


def test_schema_prints_json(capsys):
    import json

    with pytest.raises(SystemExit) as ex:
        main(["schema"])
    assert ex.value.code in (0, None)
    schema = json.loads(capsys.readouterr().out)
    assert {"city", "vehicle", "guidance", "sensors", "filter", "montecarlo", "output"} <= set(
        schema["properties"]
    )
