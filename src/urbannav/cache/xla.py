"""JAX's persistent compilation cache for the command line: a program compiled once (the closed
loop of a study's structure) is read back from disk by the next command instead of compiled again.

The cache lives in ``$URBANNAV_CACHE_DIR`` or, by default, ``$XDG_CACHE_HOME/urbannav/jax``
(``~/.cache/urbannav/jax``). ``URBANNAV_NO_COMPILE_CACHE=1`` turns it off. Programs that compile
in under half a second are not stored. The cache holds compiled XLA executables keyed by the
program, its compile options and the JAX/XLA versions, so a stale entry is never used for a
different program; deleting the folder is always safe. The settings are also exported as JAX's
environment variables, so the processes a command starts (the workers of ``--workers N``) read
and write the same folder.

With ``programs=True`` (the command line) the folder's ``programs/`` subfolder also keeps the
compiled closed loops themselves, keyed by their structure
(:mod:`urbannav.cache.programs`): a later command then skips tracing and lowering them as
well, which JAX's cache cannot (its key is the lowered program).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

import jax

from urbannav.cache.programs import ENV

#: programs faster to compile than this are not written to the cache (s)
MIN_COMPILE_TIME_S = 0.5


def cache_dir() -> Path:
    """The cache folder (not created)."""
    explicit = os.environ.get("URBANNAV_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "urbannav" / "jax"


def enable(programs: bool = False) -> Path | None:
    """Point JAX at the cache unless ``URBANNAV_NO_COMPILE_CACHE`` is set (or the folder cannot
    be created); returns the folder in use, or None. ``programs``: also keep compiled closed
    loops by structure in ``<folder>/programs`` (sets ``$URBANNAV_PROGRAM_DIR``, read by
    :class:`urbannav.sim.runners.RunnerCache`; inherited by local Dask workers)."""
    if os.environ.get("URBANNAV_NO_COMPILE_CACHE", "").strip() not in ("", "0"):
        os.environ.pop(ENV, None)
        _forget(str(cache_dir()))
        return None
    d = cache_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        os.environ.pop(ENV, None)
        return None
    if programs:
        os.environ[ENV] = str(d / "programs")
    settings = {
        "jax_compilation_cache_dir": str(d),
        "jax_persistent_cache_min_compile_time_secs": MIN_COMPILE_TIME_S,
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }
    for name, value in settings.items():
        jax.config.update(name, value)
        # ... and for the processes this one starts: a local Dask cluster's workers inherit the
        # environment, not jax.config, and JAX reads each option's upper-case variable when it
        # is imported (without this, every worker compiled every program again)
        os.environ[name.upper()] = str(value)
    return d


def _forget(folder: str) -> None:
    """Turn off JAX's cache where it points at ``folder`` because a parent process's
    :func:`enable` exported it (a cache the user configured for JAX elsewhere is left alone)."""
    name = "JAX_COMPILATION_CACHE_DIR"
    if os.environ.get(name) == folder:
        os.environ.pop(name)
        if jax.config.jax_compilation_cache_dir == folder:
            jax.config.update("jax_compilation_cache_dir", None)


@contextlib.contextmanager
def for_command() -> Iterator[Path | None]:
    """:func:`enable` with ``programs=True`` for one command; ``$URBANNAV_PROGRAM_DIR`` is put
    back as it was afterwards (a command run in-process, as the tests do, leaves the store off
    for the code that runs after it)."""
    before = os.environ.get(ENV)
    try:
        yield enable(programs=True)
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before
