"""``urbannav sweep`` (run a trade study) and ``urbannav plot`` (figures of a saved one)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from urbannav.errors import InputError


def _parse_sel(items: list[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for it in items or []:
        if "=" not in it:
            raise InputError("needs AXIS=VALUE", field="--sel", value=it)
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def register(app: typer.Typer) -> None:
    """Add ``sweep`` and ``plot`` to the top-level app."""

    @app.command("sweep")
    def sweep_cmd(
        study: Path = typer.Argument(..., help="study TOML file (base scenario + axes)"),
        out: Path | None = typer.Option(
            None, "-o", "--out", help="study folder (must not exist; not needed with --check)"
        ),
        workers: int | None = typer.Option(
            None, "--workers", help="run on a local Dask cluster of N worker processes"
        ),
        scheduler: str | None = typer.Option(
            None, "--scheduler", help="run on an existing Dask cluster: tcp://HOST:PORT"
        ),
        host: str = typer.Option(
            "127.0.0.1", "--host", help="interface of a local cluster and its dashboard"
        ),
        runs: int | None = typer.Option(None, "--runs", help="Monte Carlo runs per point"),
        set_: list[str] | None = typer.Option(
            None,
            "--set",
            help="override a field of every point, e.g. --set montecarlo.duration_s=2 (repeatable)",
        ),
        resume: bool = typer.Option(False, "--resume", help="finish an interrupted study"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing folder"),
        check: bool = typer.Option(False, "--check", help="validate every point; run nothing"),
    ) -> None:
        """Run a trade study: every point x chunk of runs as a task; one Zarr store in OUT."""
        from urbannav.sweeps import load_study, sweep

        if out is None and not check:
            raise InputError("an output folder is required unless --check is given", field="-o")
        if workers is not None and scheduler is not None:
            raise InputError(
                "give --workers or --scheduler, not both", field="--workers", value=workers
            )
        # sweep() checks these too; here they fail before the progress bar draws a line
        if workers is not None and workers < 1:
            raise InputError("must be at least 1", field="--workers", value=workers)
        st = load_study(study, runs=runs, sets=set_ or ())
        console = Console(stderr=True)
        n_tasks = len(st.points) * -(-st.runs // st.chunk_runs)
        console.print(
            f"study {st.spec.name or study.stem}: {len(st.points)} points "
            f"({' x '.join(f'{a.name} {len(a.values)}' for a in st.axes)}), {st.runs} runs each, "
            f"{n_tasks} tasks"
        )
        if check:
            return
        if out.exists() and not (resume or overwrite):
            raise InputError(
                "output folder exists; pass --resume to finish it or --overwrite to replace it",
                field="-o",
                value=str(out),
            )
        from urbannav.cli.progress import task_progress

        with task_progress(console, st.spec.name or study.stem) as progress:
            ds = sweep(
                st,
                out_dir=out,
                workers=workers,
                scheduler=scheduler,
                host=host,
                resume=resume,
                overwrite=overwrite,
                progress=progress,
                log=lambda m: console.print(m),
            )
        failed = json.loads(ds.attrs.get("failed_tasks", "[]"))
        if failed:
            console.print(
                f"[red]{len(failed)} of {n_tasks} tasks failed[/red] "
                f"(tracebacks in {out / 'errors.log'}; --resume reruns them):"
            )
            for f in failed:
                pt = ", ".join(f"{k}={v}" for k, v in f["labels"].items())
                console.print(
                    f"  point ({pt}) runs {f['runs'][0]}..{f['runs'][1] - 1}: {f['error']}"
                )
            raise typer.Exit(1)
        Console(soft_wrap=True).print(
            f"wrote {out}: {len(st.points)} points x {st.runs} runs "
            f"in {ds.attrs['elapsed_s']:.1f} s"
        )

    @app.command("plot")
    def plot_cmd(
        result: Path = typer.Argument(..., help="a study folder written by urbannav sweep"),
        x: str = typer.Option(..., "--x", help="axis on the horizontal axis"),
        lines: str | None = typer.Option(None, "--lines", help="one line per value of this axis"),
        heatmap: str | None = typer.Option(
            None, "--heatmap", help="second axis: a heat map of x against it"
        ),
        metric: str = typer.Option("rms_horizontal_final", "--metric", help="per-point metric"),
        state: str | None = typer.Option(None, "--state", help="state of a per-state metric"),
        sel: list[str] = typer.Option(None, "--sel", help="fix another axis: AXIS=VALUE"),
        logx: bool = typer.Option(False, "--logx", help="logarithmic x axis"),
        out: Path | None = typer.Option(None, "-o", "--out", help="PNG file"),
    ) -> None:
        """Plot a metric of a saved study against one axis, or a heat map over two."""
        from urbannav.sweeps import open_result
        from urbannav.sweeps.plot import plot_heatmap, plot_lines

        if lines and heatmap:
            raise InputError(
                "give --lines or --heatmap, not both", field="--heatmap", value=heatmap
            )
        ds = open_result(result)
        selected = _parse_sel(sel)
        if heatmap:
            path = out or result / f"{metric}_{x}_{heatmap}.png"
            plot_heatmap(ds, path, metric=metric, x=x, y=heatmap, state=state, sel=selected)
        else:
            path = out or result / f"{metric}_{x}{'_' + lines if lines else ''}.png"
            plot_lines(
                ds, path, metric=metric, x=x, lines=lines, state=state, sel=selected, logx=logx
            )
        Console(soft_wrap=True).print(f"wrote {path}")
