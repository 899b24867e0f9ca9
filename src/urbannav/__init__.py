"""urbannav: navigation trade studies of small unmanned aircraft in cities.

A reproduction and extension of Rufa & Atkins, "UAS Navigation in the Urban Environment:
A Systems Analysis" (2016), with JAX as the numerical core.
"""

__version__ = "0.1.0"

from urbannav.api import read_result, run  # noqa: E402
from urbannav.config import Scenario, load_scenario  # noqa: E402


def sweep(study, **kwargs):
    """Run a trade study (see :func:`urbannav.sweeps.execute.sweep`); returns the Dataset."""
    from urbannav.sweeps.execute import sweep as _sweep

    return _sweep(study, **kwargs)


__all__ = ["Scenario", "__version__", "load_scenario", "read_result", "run", "sweep"]
