"""``urbannav report DIR [-o FILE.html]``: one self-contained HTML page of a run folder
(``urbannav run``) or a study folder (``urbannav sweep``); :mod:`urbannav.report.run_report`,
docs/report.md."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add ``report`` to the top-level app."""

    @app.command("report")
    def report(
        folder: Path = typer.Argument(..., help="a run or study folder"),
        out: Path | None = typer.Option(
            None, "-o", "--out", help="the HTML file to write (default DIR/report.html)"
        ),
        interactive: bool = typer.Option(
            False, "--interactive", help="add a bokeh map and time plot (inline JS, ~1.3 MB)"
        ),
    ) -> None:
        """Write one self-contained HTML page (figures embedded, no network) of a run or study:
        error map over the city, errors and NEES against time, sensors, GNSS, wind, summary."""
        from urbannav.report.run_report import write_report

        path = write_report(folder, out, interactive=interactive)
        typer.echo(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")
