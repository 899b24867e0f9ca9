"""The progress display of the commands that run studies: a bar of finished tasks (runs for
``urbannav run``), their rate, elapsed and remaining time, on standard error. ``reproduce`` and
``run`` draw it from here; its columns are those of ``urbannav sweep``'s bar."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def columns(unit: str = "tasks") -> tuple:
    """The display's columns (shared by ``run``, ``sweep`` and ``reproduce``); ``unit``: what
    is counted (tasks, or ``run``'s runs)."""
    return (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )


@contextmanager
def task_progress(console: Console, description: str) -> Iterator[Callable[[int, int], None]]:
    """A live bar; yields ``progress(done, total)`` (tasks done so far, of ``total``). The rate
    counts only the tasks finished since the first call (a resume starts with some done)."""
    with Progress(*columns(), console=console) as prog:
        bar = prog.add_task(description, total=None, rate="")
        first: list[int] = []

        def progress(done: int, total: int) -> None:
            if not first:
                first.append(done)
            el = prog.tasks[bar].elapsed or 1e-9
            prog.update(
                bar,
                completed=done,
                total=total,
                rate=f"{(done - first[0]) * 60 / el:.1f} tasks/min",
            )

        yield progress
