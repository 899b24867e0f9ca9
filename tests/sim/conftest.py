import pytest

from urbannav.sim.runners import RunnerCache


@pytest.fixture(scope="session")
def runners():
    """Compiled closed loops shared by the engine tests (same structure -> one compile)."""
    return RunnerCache()
