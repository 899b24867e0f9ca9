"""``urbannav reproduce`` and ``urbannav bench``."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console


def _precision_of_shipped_scenarios() -> bool:
    """Turn JAX's 64-bit mode on for this process (its worker threads included) when a shipped
    paper scenario asks for ``montecarlo.precision = "float64"``: the reproduction builds its
    models in this thread and runs them in others. Returns whether the mode is on."""
    from urbannav.config import load_scenario
    from urbannav.precision import enable_globally
    from urbannav.report import paper_matrix

    sdir = paper_matrix.scenario_dir()
    return enable_globally(load_scenario(sdir / f"{t}.toml") for t in paper_matrix.TESTS)


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` and ``bench`` to the top-level app."""

    @app.command("reproduce")
    def reproduce(
        scale: str = typer.Option("quick", "--scale", help="quick (minutes) | paper (Table 7)"),
        out: Path = typer.Option(Path("results/reproduce"), "-o", "--out", help="output folder"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing folder"),
        resume: bool = typer.Option(
            False, "--resume", help="finish an interrupted reproduction (same --scale)"
        ),
        workers: int | None = typer.Option(
            None, "--workers", help="run the matrix on a local Dask cluster of N processes"
        ),
        scheduler: str | None = typer.Option(
            None, "--scheduler", help="run the matrix on an existing Dask cluster: tcp://HOST:PORT"
        ),
    ) -> None:
        """Reproduce the paper: Tables 9-10, Figs. 12-17 and B1, report.md and report.html."""
        from urbannav.report.reproduction import check_request
        from urbannav.report.reproduction import reproduce as _reproduce

        # every refusal (exit 2, one line) before anything is written or started
        check_request(
            out, scale, resume=resume, overwrite=overwrite, workers=workers, scheduler=scheduler
        )
        _precision_of_shipped_scenarios()
        console = Console(stderr=True, soft_wrap=True)
        from urbannav.cli.progress import task_progress
        from urbannav.sweeps.cluster import open_client

        def log(m: str) -> None:
            console.print(m, highlight=False)

        # the cluster first: an unreachable scheduler fails (exit 2) before the bar or folder
        client, closers = open_client(workers, scheduler, log=log)
        try:
            with task_progress(console, f"reproduce ({scale})") as progress:
                _reproduce(
                    out,
                    scale=scale,
                    overwrite=overwrite,
                    resume=resume,
                    workers=workers,
                    scheduler=scheduler,
                    client=client,
                    log=log,
                    progress=progress,
                )
        finally:
            for c in closers:
                c.close()

    @app.command("bench")
    def bench(
        as_json: bool = typer.Option(False, "--json", help="print JSON"),
        particles: int = typer.Option(1000, "--particles", min=2),
        steps: int = typer.Option(400, "--steps", min=2, help="closed-loop steps per timed call"),
        reps: int = typer.Option(3, "--reps", min=1),
        no_peers: bool = typer.Option(False, "--no-peers", help="skip FilterPy and Stone Soup"),
        peer_model: str = typer.Option(
            "numpy", "--peer-model", help="numpy (as the peers' users write it) | jax"
        ),
        turbulence: bool = typer.Option(
            False, "--turbulence", help="also the EKF in moderate Dryden turbulence (ratio)"
        ),
    ) -> None:
        """End-to-end closed-loop throughput (ENKF particle-steps/s, EKF run-steps/s) vs peers."""
        from urbannav.bench import run_bench

        if peer_model not in ("numpy", "jax"):
            from urbannav.errors import InputError

            raise InputError("must be numpy or jax", field="--peer-model", value=peer_model)
        res = run_bench(
            particles=particles,
            steps=steps,
            reps=reps,
            peers=not no_peers,
            peer_model=peer_model,
            turbulence=turbulence,
        )
        if as_json:
            typer.echo(json.dumps(res, indent=2))
            return
        c = Console(soft_wrap=True)
        c.print(f"backend {res['backend']} ({res['device']}), jax {res['jax']}")
        c.print(f"ours ENKF: {res['ours_enkf_particle_steps_per_s']:.3g} particle-steps/s")
        c.print(f"ours EKF:  {res['ours_ekf_run_steps_per_s']:.3g} run-steps/s")
        c.print(
            f"ours INS:  {res['ours_ins_run_steps_per_s']:.3g} run-steps/s "
            f"(x{res['ratio_ins_ekf']:.2f} of the EKF's; x{res['ratio_ins_ekf_same_truth']:.2f} "
            "of the EKF's with the IMU simulated in the truth too)"
        )
        if "turbulence_time_ratio" in res:
            c.print(
                f"ours EKF, still / moderate turbulence: "
                f"{res['turbulence_still_run_steps_per_s']:.3g} / "
                f"{res['turbulence_run_steps_per_s']:.3g} run-steps/s "
                f"(time x{res['turbulence_time_ratio']:.3f} of still air, alternating pairs)"
            )
        if "filterpy_particle_steps_per_s" in res:
            c.print(
                f"FilterPy EnKF: {res['filterpy_particle_steps_per_s']:.3g} particle-steps/s "
                f"(ours x{res['ratio_filterpy']:.0f})"
            )
            c.print(
                f"Stone Soup ensemble: {res['stonesoup_particle_steps_per_s']:.3g} "
                f"particle-steps/s (ours x{res['ratio_stonesoup']:.1f})"
            )
