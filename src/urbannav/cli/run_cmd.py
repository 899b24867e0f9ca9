"""``urbannav run``: one scenario's Monte Carlo study into a results folder."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress

from urbannav.config import load_scenario


def register(app: typer.Typer) -> None:
    """Add ``run`` to the top-level app."""

    @app.command("run")
    def run(
        scenario: Path = typer.Argument(..., help="scenario TOML file"),
        out: Path = typer.Option(..., "-o", "--out", help="output folder (must not exist)"),
        runs: int | None = typer.Option(None, "--runs", help="Monte Carlo runs"),
        particles: int | None = typer.Option(None, "--particles", help="ENKF members"),
        seed: int | None = typer.Option(None, "--seed", help="Monte Carlo seed"),
        set_: list[str] = typer.Option(None, "--set", help="override a field: path=value"),
        resume: bool = typer.Option(False, "--resume", help="finish an interrupted run"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing folder"),
    ) -> None:
        """Run a scenario's Monte Carlo study; write result.zarr + manifest.json into OUT."""
        from urbannav.sim.api import run_study

        sets = list(set_ or [])
        if runs is not None:
            sets.append(f"montecarlo.runs={runs}")
        if particles is not None:
            sets.append(f"filter.particles={particles}")
        if seed is not None:
            sets.append(f"montecarlo.seed={seed}")
        s = load_scenario(scenario, sets)
        from urbannav.errors import InputError as _InputError
        from urbannav.sim.model import check_scenario

        try:  # every input error (a route through a building, ...) before the bar
            check_scenario(s)
        except _InputError as err:  # name the scenario file unless the error has its own
            err.file = err.file or str(scenario)
            raise
        from urbannav.results.store import check_writable
        from urbannav.sim.api import partial_dir_for

        check_writable(out, overwrite=overwrite)
        pdir = partial_dir_for(out)
        if pdir.exists() and not (resume or overwrite):
            from urbannav.errors import InputError

            raise InputError(
                "an interrupted run is here; pass --resume to finish it or --overwrite",
                field="-o",
                value=str(out),
            )
        if pdir.exists() and resume and not overwrite:  # refuse before anything is drawn
            from urbannav.precision import scenario_dtype
            from urbannav.sim.montecarlo import check_partial, fingerprint

            mc = s.montecarlo
            fp = fingerprint(
                s,
                runs=mc.runs,
                chunk_runs=min(mc.chunk_runs, mc.runs),
                seed=mc.seed,
                dtype=scenario_dtype(s),
            )
            check_partial(pdir, fp)
        console = Console(stderr=True)
        from urbannav.cli.progress import columns

        with Progress(*columns("runs"), console=console, transient=False) as prog:
            task = prog.add_task(s.name or scenario.stem, total=s.montecarlo.runs, rate="")

            def on_chunk(done: int, total: int) -> None:
                el = prog.tasks[task].elapsed or 1e-9
                prog.update(task, completed=done, rate=f"{done / el:.1f} runs/s")

            ds = run_study(
                s,
                out,
                resume=resume,
                overwrite=overwrite,
                on_chunk=on_chunk,
                log=lambda m: console.print(m, highlight=False, soft_wrap=True),
            )
        fin = ds["rms_final"]
        Console(soft_wrap=True).print(
            f"wrote {out}: RMS at t = {float(ds.time[-1]):g} s: "
            f"x_N {float(fin.sel(state='x_N')):.3f} m, x_E {float(fin.sel(state='x_E')):.3f} m, "
            f"h {float(fin.sel(state='h')):.3f} m ({ds.attrs['elapsed_s']:.1f} s)"
        )
