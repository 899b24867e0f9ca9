"""``urbannav trim``: trim state and inputs, LQR gain (Table C1 layout) and closed-loop poles."""

from __future__ import annotations

import json
import math

import typer
from rich.console import Console
from rich.table import Table

from urbannav.states import FEEDBACK_STATES, INPUT_NAMES, STATE_NAMES


def trim_report(
    airspeed_mps: float = 30.0,
    gamma_deg: float = 0.0,
    alt_m: float = 50.0,
    rho_bar: float = 10.0,
    aircraft_name: str = "aerosonde-paper",
) -> dict:
    """The data ``urbannav trim`` prints: keys ``state``, ``input`` (name -> value),
    ``lqr_gain`` (4 x 11, rows ``INPUT_NAMES``, columns ``feedback_states``),
    ``feedback_states``, ``closed_loop_eigenvalues`` (list of ``[re, im]`` pairs, sorted by
    real part), plus ``airspeed_mps``, ``gamma_rad``, ``alt_m``, ``rho_bar``, ``aircraft``.
    Raises :class:`urbannav.errors.InputError` when no trim exists."""
    from urbannav.vehicle.lqr import closed_loop_eigenvalues, design
    from urbannav.vehicle.params import aircraft
    from urbannav.vehicle.trim import trim

    params = aircraft(aircraft_name)
    gamma = math.radians(gamma_deg)
    tr = trim(params, airspeed_mps, gamma, alt_m)
    K, A, B = design(params, tr.x, tr.u, rho_bar)
    ev = closed_loop_eigenvalues(A, B, K)
    return {
        "aircraft": aircraft_name,
        "airspeed_mps": float(airspeed_mps),
        "gamma_rad": gamma,
        "alt_m": float(alt_m),
        "rho_bar": float(rho_bar),
        "state": {n: float(v) for n, v in zip(STATE_NAMES, tr.x, strict=True)},
        "input": {n: float(v) for n, v in zip(INPUT_NAMES, tr.u, strict=True)},
        "feedback_states": list(FEEDBACK_STATES),
        "lqr_gain": [[float(v) for v in row] for row in K],
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
    }


def _print_tables(rep: dict) -> None:
    con = Console()
    units = {"x_N": "m", "x_E": "m", "h": "m", "V_T": "m/s", "p": "rad/s", "q": "rad/s"}
    units["r"] = "rad/s"
    t = Table(
        title=f"trim: V_T = {rep['airspeed_mps']:g} m/s, gamma = "
        f"{math.degrees(rep['gamma_rad']):g} deg, h = {rep['alt_m']:g} m ({rep['aircraft']})"
    )
    t.add_column("state")
    t.add_column("value", justify="right")
    t.add_column("unit")
    for n, v in rep["state"].items():
        t.add_row(n, f"{v:.6g}", units.get(n, "rad"))
    con.print(t)
    t = Table(title="trim inputs")
    t.add_column("input")
    t.add_column("value", justify="right")
    t.add_column("unit")
    for n, v in rep["input"].items():
        t.add_row(n, f"{v:.6g}", "N" if n == "F_T" else "rad")
    con.print(t)
    t = Table(title=f"LQR gain K (rho_bar = {rep['rho_bar']:g}; u = K (x_cmd - x) + u_trim)")
    t.add_column("")
    for n in rep["feedback_states"]:
        t.add_column(n, justify="right")
    for n, row in zip(INPUT_NAMES, rep["lqr_gain"], strict=True):
        t.add_row(n, *(f"{v:.4f}" for v in row))
    Console(width=max(con.width, 150)).print(t)
    t = Table(title="closed-loop eigenvalues (A - B K, 11 feedback states)")
    t.add_column("re", justify="right")
    t.add_column("im", justify="right")
    for re_, im_ in rep["closed_loop_eigenvalues"]:
        t.add_row(f"{re_:.4f}", f"{im_:.4f}")
    con.print(t)


def register(app: typer.Typer) -> None:
    """Add the ``trim`` verb to the top-level app."""

    @app.command("trim")
    def trim_verb(
        airspeed_mps: float = typer.Option(30.0, "--airspeed-mps", help="true airspeed, m/s"),
        gamma_deg: float = typer.Option(0.0, "--gamma-deg", help="flight-path angle, deg"),
        alt_m: float = typer.Option(50.0, "--alt-m", help="altitude, m"),
        rho_bar: float = typer.Option(10.0, "--rho-bar", help="LQR weighting (Appendix C)"),
        aircraft_name: str = typer.Option("aerosonde-paper", "--aircraft", help="parameter set"),
        as_json: bool = typer.Option(False, "--json", help="print JSON instead of tables"),
    ) -> None:
        """Trim the aircraft, design the LQR and print state, inputs, gains and poles."""
        rep = trim_report(airspeed_mps, gamma_deg, alt_m, rho_bar, aircraft_name)
        if as_json:
            typer.echo(json.dumps(rep, indent=2))
        else:
            _print_tables(rep)
