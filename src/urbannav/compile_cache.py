"""JAX's persistent compilation cache for the command line: a program compiled once (the closed
loop of a study's structure) is read back from disk by the next command instead of compiled again.

The cache lives in ``$URBANNAV_CACHE_DIR`` or, by default, ``$XDG_CACHE_HOME/urbannav/jax``
(``~/.cache/urbannav/jax``). ``URBANNAV_NO_COMPILE_CACHE=1`` turns it off. Programs that compile
in under half a second are not stored. The cache holds compiled XLA executables keyed by the
program, its compile options and the JAX/XLA versions, so a stale entry is never used for a
different program; deleting the folder is always safe.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

#: programs faster to compile than this are not written to the cache (s)
MIN_COMPILE_TIME_S = 0.5


def cache_dir() -> Path:
    """The cache folder (not created)."""
    explicit = os.environ.get("URBANNAV_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "urbannav" / "jax"


def enable() -> Path | None:
    """Point JAX at the cache unless ``URBANNAV_NO_COMPILE_CACHE`` is set (or the folder cannot
    be created); returns the folder in use, or None."""
    if os.environ.get("URBANNAV_NO_COMPILE_CACHE", "").strip() not in ("", "0"):
        return None
    d = cache_dir()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return d
