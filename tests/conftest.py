"""Test configuration: float64 everywhere, as the conventions ask."""

import os

os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

from urbannav.sim.runners import RunnerCache  # noqa: E402


@pytest.fixture(scope="session")
def runners():
    """Compiled closed loops shared by every test of the session (same structure -> one
    compile); tests/sim/conftest.py keeps its own for the engine tests."""
    return RunnerCache()
