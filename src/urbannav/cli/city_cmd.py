"""``urbannav city``: render, info and classify a city (preset, scenario .toml or data file)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.console import Console

from urbannav.errors import InputError

city_app = typer.Typer(help="Urban environments: render, describe, classify.", no_args_is_help=True)


def city_info(city) -> dict:
    """Counts, height statistics and extent of a City (JSON-ready)."""
    from urbannav.city.render import extent

    h = city.bldg_height_m[city.bldg_mask]
    stats = {}
    if h.size:
        stats = {
            "min": float(h.min()),
            "max": float(h.max()),
            "mean": float(h.mean()),
            "median": float(np.median(h)),
        }
    n0, n1, e0, e1 = extent(city, margin_m=0.0)
    return {
        "blocks": city.n_blocks,
        "buildings": city.n_buildings,
        "walls": int(city.wall_mask.sum()),
        "intersections": int(city.inter_mask.sum()),
        "streets": int(city.street_mask.sum()),
        "sky_bridges": city.n_sky_bridges,
        "antennas": city.n_antennas,
        "height_m": stats,
        "extent_m": {"x_N": [n0, n1], "x_E": [e0, e1]},
        "origin_lonlat": None
        if np.isnan(city.origin_lonlat).any()
        else [float(v) for v in city.origin_lonlat],
    }


@city_app.command("info")
def info(
    city: str = typer.Argument(..., help="preset name, scenario .toml, .geojson or .pbf"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Counts (blocks, buildings, sky bridges, antennas), heights and extent."""
    from urbannav.city.build import city_from_arg

    d = city_info(city_from_arg(city))
    if as_json:
        print(json.dumps(d))
        return
    from rich.table import Table

    t = Table(title=f"city {city}")
    t.add_column("item")
    t.add_column("value")
    for k, v in d.items():
        t.add_row(k, json.dumps(v))
    Console().print(t)


@city_app.command("classify")
def classify_cmd(
    city: str = typer.Argument(..., help="preset name, scenario .toml, .geojson or .pbf"),
    x_n: float = typer.Argument(..., metavar="X_N"),
    x_e: float = typer.Argument(..., metavar="X_E"),
    h: float = typer.Argument(..., metavar="H"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """ALT and SL class at one point (paper Sec. III.D), e.g. ``ALT-2 SL-1``."""
    import jax.numpy as jnp

    from urbannav.city.build import city_from_arg
    from urbannav.city.classify import alt_class, block_context

    if not all(np.isfinite([x_n, x_e, h])):
        raise InputError("coordinates must be finite", field="X_N X_E H", value=(x_n, x_e, h))
    c = city_from_arg(city)
    tall, short, sl = block_context(c, jnp.array([x_n, x_e, h]))
    alt = int(alt_class(jnp.asarray(h), tall, short))
    sl = int(sl)
    if as_json:
        fin = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731
        print(
            json.dumps(
                {
                    "alt": alt,
                    "sl": sl,
                    "tallest_m": fin(tall),
                    "shortest_m": fin(short),
                    "position_m": [x_n, x_e, h],
                }
            )
        )
    else:
        print(f"ALT-{alt} SL-{sl}")


@city_app.command("render")
def render_cmd(
    city: str = typer.Argument(..., help="preset name, scenario .toml, .geojson or .pbf"),
    out: Path = typer.Option(..., "-o", "--output", help="PNG file to write"),
    path: str = typer.Option(
        None,
        "--path",
        help="centreline:H, sinusoid-up:H[:AMP[:WAVELENGTH]], sinusoid-down:..., "
        "route:SCENARIO.toml (its planned route), or a CSV of x_N,x_E,h",
    ),
) -> None:
    """3D view from south to north and plan view by SL class; with --path the altitude profile by ALT class."""
    from urbannav.city.build import city_from_arg
    from urbannav.city.render import render
    from urbannav.report.paths import path_from_spec

    if out.suffix.lower() != ".png":
        raise InputError("output must be a .png file", field="-o", value=str(out))
    if not out.parent.exists():
        raise InputError("output folder does not exist", field="-o", value=str(out))
    c = city_from_arg(city)
    p = path_from_spec(path) if path else None
    render(c, out, path=p, title=f"{city}" + (f", path {path}" if path else ""))
    Console(stderr=True).print(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add the ``city`` command group."""
    from urbannav.cli import gnss_cmd

    gnss_cmd.register(city_app)
    app.add_typer(city_app, name="city")
