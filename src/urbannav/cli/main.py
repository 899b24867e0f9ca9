"""The ``urbannav`` command: a thin layer that parses, loads, runs, saves and reports.

Exit status: 0 success; 2 bad input (one line ``error: FILE: field: what (got VALUE)`` on
stderr, no traceback); 1 internal error.
"""

from __future__ import annotations

import os
import sys

import typer

from urbannav.errors import InputError


def build_app() -> typer.Typer:
    """A fresh top-level app with every command group attached."""
    app = typer.Typer(
        name="urbannav",
        help="Navigation trade studies of small unmanned aircraft in cities.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    _register(app)
    return app


def _register(app: typer.Typer) -> None:
    """Attach each command group. One line per verb; a verb that does not exist is absent."""
    from urbannav.cli import scenario_cmds

    scenario_cmds.register(app)
    # --- verbs registered by their subpackages (one line each) ---
    from urbannav.cli import city_cmd

    city_cmd.register(app)
    from urbannav.cli import trim_cmd

    trim_cmd.register(app)
    from urbannav.cli import sensors_cmd

    sensors_cmd.register(app)
    from urbannav.cli import run_cmd

    run_cmd.register(app)
    from urbannav.cli import reproduce_cmd

    reproduce_cmd.register(app)
    from urbannav.cli import sweep_cmd

    sweep_cmd.register(app)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point; maps :class:`InputError` to exit status 2."""
    app = build_app()
    try:
        rc = app(args=argv, standalone_mode=False)
    except InputError as err:
        print(err.one_line(), file=sys.stderr)
        sys.exit(2)
    except typer.Exit as ex:
        sys.exit(ex.exit_code)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as ex:  # noqa: BLE001  # click usage errors and internal errors
        import click

        if isinstance(ex, click.exceptions.UsageError):
            print(f"error: {ex.format_message()}", file=sys.stderr)
            sys.exit(2)
        if isinstance(ex, click.exceptions.Abort):
            print("error: aborted", file=sys.stderr)
            sys.exit(130)
        if os.environ.get("URBANNAV_DEBUG"):
            raise
        print(f"internal error: {type(ex).__name__}: {ex}", file=sys.stderr)
        sys.exit(1)
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":
    main()
