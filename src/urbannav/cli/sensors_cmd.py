"""``urbannav sensors``: the sensor catalogue of the paper (Tables 1, 4, 5, 6, A1)."""

from __future__ import annotations

import json

import typer

LIST_HELP = """Print the sensor catalogue (Tables 1, 4, 5, 6, A1).

With --json, one JSON object on stdout:

\b
  types.TYPE: {description, states [..], rate_hz, delay_s, source,
               noise.STATE: {sigma, unit, sigma_si, unit_si, source}
                          | {table: NAME} | {model: "optical_flow"}}
  tables.NAME: {unit, source, values.ALT-i.SL-j: sigma, towers (LTE only)}
               gps_horizontal, gps_vertical: Table 5; lte_horizontal: Table 6
  camera: {pixel_sigma, focal_length_mm, pixel_pitch_um, resolution_px,
           max_range_m, in_intersection, source}   (Eqs. 5-6)
  survey: [{name, sensor, unit, values.STATE, ref}]  (Table A1)

Units: 'unit' as printed in the paper; 'sigma_si' in the state's unit (m, m/s, rad, rad/s).
"""


def register(app: typer.Typer) -> None:
    """Add the ``sensors`` command group (``sensors list``) to ``app``."""
    sensors = typer.Typer(
        name="sensors", help="The sensor catalogue (Tables 1, 4, 5, 6, A1).", no_args_is_help=True
    )

    @sensors.command("list", help=LIST_HELP)
    def list_cmd(
        as_json: bool = typer.Option(False, "--json", help="Print the catalogue as JSON."),
    ) -> None:
        from urbannav.sensors import catalogue

        data = catalogue.as_json_dict()
        if as_json:
            typer.echo(json.dumps(data, indent=2))
            return
        _print_rich(data)

    app.add_typer(sensors, name="sensors")


def _fmt_noise(spec: dict) -> str:
    if "table" in spec:
        return f"table {spec['table']}"
    if "model" in spec:
        return "Eqs. 5-6"
    return f"{spec['sigma']:g} {spec['unit']}"


def _print_rich(data: dict) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console()
    t = Table(title="Sensor types (Tables 1, 4)")
    for col in ("type", "rate Hz", "delay s", "measured states (1-sigma)"):
        t.add_column(col)
    for name, ty in data["types"].items():
        noise = ", ".join(f"{s} {_fmt_noise(spec)}" for s, spec in ty["noise"].items())
        t.add_row(name, f"{ty['rate_hz']:g}", f"{ty['delay_s']:g}", noise)
    console.print(t)

    for name, tb in data["tables"].items():
        tt = Table(title=f"{name}: 1-sigma in {tb['unit']}", caption=escape(tb["source"]))
        tt.add_column("")
        sls = list(next(iter(tb["values"].values())).keys())
        for sl in sls:
            tt.add_column(sl)
        for alt, row in tb["values"].items():
            cells = []
            for sl in sls:
                cell = f"{row[sl]:g}"
                if "towers" in tb:
                    cell += f" ({tb['towers'][alt][sl]})"
                cells.append(cell)
            tt.add_row(alt, *cells)
        console.print(tt)

    cam = data["camera"]
    console.print(
        "Optical flow (Eqs. 5-6): "
        + ", ".join(f"{k} = {v}" for k, v in cam.items() if k != "source")
        + "; FR = the instance's rate_hz"
    )

    ts = Table(title="Table A1 survey (use the name in noise.STATE)")
    ts.add_column("name", no_wrap=True)
    for col in ("sensor", "1-sigma", "ref"):
        ts.add_column(col)
    for e in data["survey"]:
        vals = ", ".join(f"{k} {v:g}" for k, v in e["values"].items())
        ts.add_row(e["name"], e["sensor"], f"{vals} {e['unit']}", escape(e["ref"]))
    console.print(ts)
