"""`urbannav sensors list [--json]`."""

import json

import typer
from typer.testing import CliRunner

from urbannav.cli import sensors_cmd


def _app():
    app = typer.Typer()
    sensors_cmd.register(app)

    @app.command("noop")  # a second command keeps the group addressable by name
    def _noop() -> None:
        pass

    return app


def test_list_json_shows_tables_4_5_6():
    r = CliRunner().invoke(_app(), ["sensors", "list", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    t = d["types"]
    assert (t["gps"]["rate_hz"], t["gps"]["delay_s"]) == (1.0, 0.1)
    assert (t["vision"]["rate_hz"], t["vision"]["delay_s"]) == (6.67, 0.15)
    assert (t["ahrs"]["rate_hz"], t["ahrs"]["delay_s"]) == (100.0, 0.0)
    assert (t["ads"]["rate_hz"], t["ads"]["delay_s"]) == (50.0, 0.0)
    assert (t["lte"]["rate_hz"], t["lte"]["delay_s"]) == (0.25, 4.0)
    assert t["gps"]["noise"]["x_N"] == {"table": "gps_horizontal"}
    assert t["ahrs"]["noise"]["psi"]["sigma"] == 8.27 and t["ahrs"]["noise"]["psi"]["unit"] == "deg"
    tb = d["tables"]
    assert tb["gps_horizontal"]["values"]["ALT-3"]["SL-1"] == 10.25
    assert tb["gps_vertical"]["values"]["ALT-3"]["SL-1"] == 31.98
    assert tb["gps_vertical"]["values"]["ALT-1"]["SL-2"] == 7.2
    assert tb["lte_horizontal"]["values"]["ALT-2"]["SL-2"] == 3.48
    assert tb["lte_horizontal"]["values"]["ALT-3"]["SL-3"] == 6.26
    assert tb["lte_horizontal"]["towers"]["ALT-3"]["SL-1"] == "7-10"
    assert set(t) == {
        "gps", "ahrs", "ads", "imu", "vision", "lte", "gps_imu", "ads_imu", "range", "gnss",
        "baro", "magnetometer", "inertial", "gnss_velocity",
    }  # fmt: skip
    names = {e["name"] for e in d["survey"]}
    assert "a1.gps.vt.langelaan2011" in names
    assert d["camera"]["pixel_sigma"] == 4.54


def test_list_rich_table():
    r = CliRunner().invoke(_app(), ["sensors", "list"])
    assert r.exit_code == 0, r.output
    for text in ("gps", "6.67", "31.98", "3.48", "a1.ahrs.att.microstrain2013"):
        assert text in r.stdout


def test_help_documents_json_layout():
    r = CliRunner().invoke(_app(), ["sensors", "list", "--help"])
    assert r.exit_code == 0
    assert "tables.NAME" in r.stdout and "sigma_si" in r.stdout
