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
    from urbannav.report import paper

    sdir = paper.scenario_dir()
    return enable_globally(load_scenario(sdir / f"{t}.toml") for t in paper.TESTS)


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` and ``bench`` to the top-level app."""

    @app.command("reproduce")
    def reproduce(
        scale: str = typer.Option("quick", "--scale", help="quick (minutes) | paper (Table 7)"),
        out: Path = typer.Option(Path("results/reproduce"), "-o", "--out", help="output folder"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing folder"),
    ) -> None:
        """Reproduce the paper: Tables 9-10, Figs. 12-17 and B1, and report.md."""
        from urbannav.report.paper import SCALES
        from urbannav.report.paper import reproduce as _reproduce
        from urbannav.results.store import check_writable

        if scale not in SCALES:
            from urbannav.errors import InputError

            raise InputError(f"must be one of {', '.join(SCALES)}", field="--scale", value=scale)
        check_writable(out, overwrite=overwrite)
        _precision_of_shipped_scenarios()
        console = Console(stderr=True, soft_wrap=True)
        _reproduce(
            out, scale=scale, overwrite=overwrite, log=lambda m: console.print(m, highlight=False)
        )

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
    ) -> None:
        """End-to-end closed-loop throughput (ENKF particle-steps/s, EKF run-steps/s) vs peers."""
        from urbannav.bench import run_bench

        if peer_model not in ("numpy", "jax"):
            from urbannav.errors import InputError

            raise InputError("must be numpy or jax", field="--peer-model", value=peer_model)
        res = run_bench(
            particles=particles, steps=steps, reps=reps, peers=not no_peers, peer_model=peer_model
        )
        if as_json:
            typer.echo(json.dumps(res, indent=2))
            return
        c = Console(soft_wrap=True)
        c.print(f"backend {res['backend']} ({res['device']}), jax {res['jax']}")
        c.print(f"ours ENKF: {res['ours_enkf_particle_steps_per_s']:.3g} particle-steps/s")
        c.print(f"ours EKF:  {res['ours_ekf_run_steps_per_s']:.3g} run-steps/s")
        if "filterpy_particle_steps_per_s" in res:
            c.print(
                f"FilterPy EnKF: {res['filterpy_particle_steps_per_s']:.3g} particle-steps/s "
                f"(ours x{res['ratio_filterpy']:.0f})"
            )
            c.print(
                f"Stone Soup ensemble: {res['stonesoup_particle_steps_per_s']:.3g} "
                f"particle-steps/s (ours x{res['ratio_stonesoup']:.1f})"
            )
