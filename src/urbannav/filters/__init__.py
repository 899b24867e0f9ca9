"""State estimation: EKF (Eqs. 8-11), ENKF (Eqs. 12-18, B1-B2) and UKF, each behind one
interface (:mod:`urbannav.filters.interface`) and a registry (:mod:`urbannav.filters.registry`),
with stochastic cloning for delayed measurements (Sec. III.E), and the per-step fusion layer the
engine calls (:mod:`urbannav.filters.fusion`)."""

from urbannav.filters import ekf, enkf, fusion, interface, linalg, registry
from urbannav.filters.fusion import Filter, FilterInfo, FusedSensor, make_filter
from urbannav.filters.interface import Estimator, MeasModel, UpdateInfo

__all__ = [
    "Estimator",
    "Filter",
    "FilterInfo",
    "FusedSensor",
    "MeasModel",
    "UpdateInfo",
    "ekf",
    "enkf",
    "fusion",
    "interface",
    "linalg",
    "make_filter",
    "registry",
]
