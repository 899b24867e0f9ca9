"""Command line of urbannav (typer + rich). Entry point: :func:`urbannav.cli.main.main`."""
