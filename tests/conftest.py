"""Test configuration: float64 everywhere, as the conventions ask."""

import atexit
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
