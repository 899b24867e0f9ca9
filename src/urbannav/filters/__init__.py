"""State estimation: EKF (Eqs. 8-11), ENKF (Eqs. 12-18, B1-B2) and UKF, each a subclass of one
base class (:class:`urbannav.filters.interface.Estimator`) with a registry
(:mod:`urbannav.filters.registry`), with stochastic cloning for delayed measurements
(Sec. III.E). The per-step fusion the engine calls is :mod:`urbannav.sim.fusion`."""

from urbannav.filters import ekf, enkf, gaussian, interface, linalg, registry, ukf
from urbannav.filters.gaussian import GaussianEstimator, GaussianState
from urbannav.filters.interface import Estimator, UpdateInfo
from urbannav.measurement import MeasModel

__all__ = [
    "Estimator",
    "GaussianEstimator",
    "GaussianState",
    "MeasModel",
    "UpdateInfo",
    "ekf",
    "enkf",
    "gaussian",
    "interface",
    "linalg",
    "registry",
    "ukf",
]
