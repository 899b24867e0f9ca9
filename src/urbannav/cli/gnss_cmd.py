"""``urbannav city gnss``: maps of received satellites, HDOP and predicted horizontal fix
error over a city at a flight altitude, with a sky plot at one point (docs/gnss.md)."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console

from urbannav.errors import InputError


def _floats(text: str, n: tuple[int, ...], field: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError("expected comma-separated numbers", field=field, value=text) from None
    if len(vals) not in n or not all(math.isfinite(v) for v in vals):
        raise InputError(f"expected {' or '.join(map(str, n))} finite numbers", field=field,
                         value=text)  # fmt: skip
    return vals


def gnss_cmd(
    city: str = typer.Argument(..., help="preset name, scenario .toml, .geojson or .pbf"),
    out: Path = typer.Option(..., "-o", "--output", help="PNG file to write"),
    time: str = typer.Option("2024-06-01T12:00:00Z", "--time", help="UTC epoch (ISO 8601)"),
    alt: float = typer.Option(50.0, "--alt", help="flight altitude h (m above ground)"),
    nlos: str = typer.Option("reflect", "--nlos", help="exclude | reflect"),
    constellation: str = typer.Option(
        "gps+galileo", "--constellation", help="gps, galileo or gps+galileo (nominal)"
    ),
    almanac: str = typer.Option(None, "--almanac", help="YUMA (.alm/.yuma) or SEM (.al3) file"),
    origin: str = typer.Option(
        None,
        "--origin",
        help="LAT,LON[,H] of the local origin (default: the data's, or "
        "Ann Arbor for generated cities)",
    ),
    at: str = typer.Option(None, "--at", help="X_N,X_E of the sky plot (default: map centre)"),
    step: float = typer.Option(None, "--step-m", help="grid spacing (m); default ~4000 points"),
    mask: float = typer.Option(10.0, "--mask-deg", help="elevation mask (deg)"),
    max_sats: int = typer.Option(
        12, "--max-sats", help="receiver channels (4..64), as the gnss sensor's max_sats"
    ),
) -> None:
    """Received satellites, HDOP and predicted horizontal error maps, and a sky plot."""
    import jax

    jax.config.update("jax_enable_x64", True)
    # issue 29: the command waits for every result as soon as it is dispatched, so the CPU
    # client's asynchronous dispatch gains it nothing, and a process whose main thread waited
    # on an asynchronously dispatched visibility result hung (2 of 6 runs; cf. the XLA CPU
    # async-dispatch hangs jax-ml/jax#25861). Computations run inline in the calling thread.
    # The flag is read when the CPU client is made: in the console command that is here (the
    # first computation); a process that has computed already keeps its client. Restored after.
    before = jax.config.values.get(_ASYNC_DISPATCH, True)
    jax.config.update(_ASYNC_DISPATCH, False)
    try:
        _gnss(city, out, time, alt, nlos, constellation, almanac, origin, at, step, mask, max_sats)
    finally:
        jax.config.update(_ASYNC_DISPATCH, before)


_ASYNC_DISPATCH = "jax_cpu_enable_async_dispatch"


def _gnss(city, out, time, alt, nlos, constellation, almanac, origin, at, step, mask,
          max_sats) -> None:  # fmt: skip
    import numpy as np

    from urbannav.city.build import city_from_arg
    from urbannav.city.render import extent
    from urbannav.gnss import sky_at
    from urbannav.gnss.maps import draw, grid_maps
    from urbannav.gnss.visibility import check_options

    if out.suffix.lower() != ".png":
        raise InputError("output must be a .png file", field="-o", value=str(out))
    if not out.parent.exists():
        raise InputError("output folder does not exist", field="-o", value=str(out))
    if not (math.isfinite(alt) and 0.0 <= alt <= 10000.0):
        raise InputError("must be finite, in [0, 10000] m", field="--alt", value=alt)
    if step is not None and not (math.isfinite(step) and step > 0):
        raise InputError("must be > 0", field="--step-m", value=step)
    check_options(nlos, mask, 8)
    if not 4 <= max_sats <= 64:
        raise InputError("must be in [4, 64]", field="--max-sats", value=max_sats)
    org = _floats(origin, (2, 3), "--origin") if origin else None
    c = city_from_arg(city)
    sky = sky_at(c, time, constellation=constellation, almanac=almanac, origin=org)
    n0, n1, e0, e1 = extent(c, margin_m=20.0)
    if step is None:
        step = max(2.0, math.sqrt((n1 - n0) * (e1 - e0) / 4000.0))
    if at:
        xn, xe = _floats(at, (2,), "--at")
    else:
        xn, xe = 0.5 * (n0 + n1), 0.5 * (e0 + e1)
    sat = sky.positions(0.0)
    # the receiver's visibility (gnss.visibility.receiver_visibility): an unhealthy satellite
    # of the almanac is never received, as in the simulation's gnss sensor
    healthy = np.asarray(sky.healthy, bool)
    maps = grid_maps(c, sat, healthy=healthy, alt_m=alt, step_m=step, nlos=nlos, mask_deg=mask,
                     max_sats=max_sats)  # fmt: skip
    o = sky.origin
    title = (f"{city}: {constellation if almanac is None else almanac} at {time}, h = {alt:g} m, "
             f"nlos = {nlos}, origin {o.lat_deg:.4f}, {o.lon_deg:.4f}, grid {step:.1f} m")  # fmt: skip
    draw(c, sat, maps, out, healthy=healthy, sky_point=(xn, xe, alt), title=title, nlos=nlos,
         mask_deg=mask, max_sats=max_sats, names=sky.almanac.names())  # fmt: skip
    nr = maps.n_received[maps.n_received >= 0]
    Console(stderr=True).print(
        f"wrote {out}: received satellites median {np.median(nr):.0f} (min {nr.min()}), "
        f"fix at {np.mean(nr >= 4) * 100:.0f}% of points, median HDOP "
        f"{np.nanmedian(maps.hdop):.2f}, median predicted horizontal error "
        f"{np.nanmedian(maps.h_err_m):.1f} m"
    )


def register(city_app: typer.Typer) -> None:
    """Add ``gnss`` to the ``city`` group (idempotent)."""
    if any(getattr(c, "name", None) == "gnss" for c in city_app.registered_commands):
        return
    city_app.command("gnss")(gnss_cmd)
