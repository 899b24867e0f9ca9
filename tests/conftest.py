"""Test configuration: float64 everywhere, as the conventions ask."""

import atexit
import gc
import os
import shutil
import tempfile

os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# the persistent compilation cache (urbannav.cache.xla) goes to a per-session folder, never
# into the user's cache; made here in the pytest-xdist controller, before its workers start, so
# that the workers share it (a program one worker compiled is read back by the other); the
# workers inherit the variable and make none. The process that made it removes it when it exits
# (after every worker has ended; also when pytest stops at a usage error); a folder the caller
# named is left alone.
_SESSION_CACHE_DIR = (
    None
    if os.environ.get("URBANNAV_CACHE_DIR")
    else tempfile.mkdtemp(prefix="urbannav-test-jax-cache-")
)
if _SESSION_CACHE_DIR is not None:
    os.environ["URBANNAV_CACHE_DIR"] = _SESSION_CACHE_DIR
    atexit.register(shutil.rmtree, _SESSION_CACHE_DIR, ignore_errors=True)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from urbannav.cache import xla  # noqa: E402

# every test, not only the CLI's, reads and writes the session's cache (same programs compiled
# by different test modules or workers are compiled once)
xla.enable()
# ... but not the store of compiled closed loops by structure (urbannav.cache.programs): its
# key is the package's files, so a test that monkeypatches an engine function would be given
# the unpatched program; the tests that exercise the store give it a folder of their own
os.environ.pop("URBANNAV_PROGRAM_DIR", None)

import pytest  # noqa: E402

from urbannav.sim.runners import RunnerCache  # noqa: E402


@pytest.fixture(scope="session")
def runners():
    """Compiled closed loops shared by every test of the session (same structure -> one
    compile); tests/sim/conftest.py keeps its own for the engine tests."""
    return RunnerCache()


def _memory_maps() -> int:
    """The number of memory mappings of this process (0 where ``/proc`` has none)."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


def _map_limit() -> int:
    """The kernel's limit on one process's memory mappings (``vm.max_map_count``)."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return 65530


@pytest.fixture(autouse=True)
def _release_compiled_programs():
    """Drop JAX's in-memory compiled programs after a test once this process holds more than
    half the kernel's memory mappings.

    Every program XLA's CPU backend compiles maps its code into the process (about 6 mappings
    for a small function, more for a closed loop), and they stay until the program is dropped.
    A pytest-xdist worker that runs half the suite compiles thousands of programs: measured on
    the 2-core VM, each worker passed 15,000 mappings within 6 minutes of the suite, and
    ``vm.max_map_count`` is 65,530 there; past it an mmap fails inside XLA and the worker dies
    with a segmentation fault and no Python traceback ("node down: Not properly terminated",
    seen in CI and in four local runs, each time late in the run). ``jax.clear_caches()``
    releases them (measured: 300 small programs, 1,858 mappings, all released). The programs
    are compiled again where a later test needs one, through the session's persistent cache,
    so this is done only when needed. Counting the mappings costs a few milliseconds a test.
    One test can still pass the limit alone: ``tests/gnss/test_nlos_mitigation.py`` once
    held 34,000 mappings in one test by calling the acquisition eagerly (each call compiled
    its ``lax.cond``s again); it is jitted now, and a test should be."""
    yield
    if _memory_maps() > _map_limit() // 2:
        jax.clear_caches()
        gc.collect()
