"""urbannav: navigation trade studies of small unmanned aircraft in cities.

A reproduction and extension of Rufa & Atkins, "UAS Navigation in the Urban Environment:
A Systems Analysis" (2016), with JAX as the numerical core.

The package root is the top floor (docs/architecture.md, "Layers"): it re-exports the notebook
API and imports nothing below that imports it back.
"""

import importlib.metadata

from urbannav.api import read_result, run
from urbannav.config import Scenario, load_scenario
from urbannav.sweeps.execute import sweep

__version__ = importlib.metadata.version("urbannav")

__all__ = ["Scenario", "__version__", "load_scenario", "read_result", "run", "sweep"]
