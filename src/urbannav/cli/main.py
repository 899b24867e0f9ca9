"""The ``urbannav`` command: a thin layer that parses, loads, runs, saves and reports.

Exit status: 0 success; 2 bad input (one line ``error: FILE: field: what (got VALUE)`` on
stderr, no traceback) or a usage error (click's usage message, with its "did you mean" hint);
1 internal error.
"""

from __future__ import annotations

import os
import sys

import typer

from urbannav.cache import xla
from urbannav.errors import InputError


def _click_exceptions() -> tuple[tuple[type, ...], tuple[type, ...]]:
    """(ClickException, Abort) classes of every click the app may raise: typer >= 0.22 vendors
    its own copy (``typer._click``), older typer uses the ``click`` package."""
    import importlib

    clicks, aborts = [], [typer.Abort]
    for mod in ("typer._click.exceptions", "click.exceptions"):
        try:
            m = importlib.import_module(mod)
        except ImportError:
            continue
        for name, into in (("ClickException", clicks), ("Abort", aborts)):
            cls = getattr(m, name, None)
            if isinstance(cls, type) and issubclass(cls, BaseException):
                into.append(cls)
    return tuple(clicks), tuple(aborts)


def _show_click_error(ex) -> None:
    """What click's standalone mode prints: for a usage error the usage line, the ``--help`` hint
    and ``Error: ...`` (with click's "did you mean" suggestion); the help text when a group was
    called without a command (typer has printed it already)."""
    if type(ex).__name__ == "NoArgsIsHelpError" and not ex.format_message().strip():
        return
    ex.show(file=sys.stderr)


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
    from urbannav.cli import report_cmd

    report_cmd.register(app)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point; maps :class:`InputError` to exit status 2, a usage error
    (unknown command or option, missing or malformed argument) to click's usage message and
    exit status 2."""
    with xla.for_command():
        _main(argv)


def _main(argv: list[str] | None) -> None:
    app = build_app()
    clicks, aborts = _click_exceptions()
    try:
        from urbannav.sim.montecarlo import dispatch_threads

        dispatch_threads()  # a bad $URBANNAV_THREADS is refused before any work (exit 2)
        rc = app(args=argv, prog_name="urbannav", standalone_mode=False)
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
    except clicks as ex:  # usage errors (exit_code 2) and click's own errors (1)
        _show_click_error(ex)
        sys.exit(ex.exit_code)
    except aborts:
        print("error: aborted", file=sys.stderr)
        sys.exit(130)
    except Exception as ex:  # noqa: BLE001  # internal errors
        if os.environ.get("URBANNAV_DEBUG"):
            raise
        print(f"internal error: {type(ex).__name__}: {ex}", file=sys.stderr)
        sys.exit(1)
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":
    main()
