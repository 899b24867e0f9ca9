"""State estimation: EKF (Eqs. 8-11) and ENKF (Eqs. 12-18, B1-B2) with stochastic cloning for
delayed measurements (Sec. III.E), and the per-step fusion layer the engine calls."""

from urbannav.filters import delayed, ekf, enkf, fusion, linalg
from urbannav.filters.fusion import Filter, FilterInfo, FusedSensor, make_filter

__all__ = [
    "Filter",
    "FilterInfo",
    "FusedSensor",
    "delayed",
    "ekf",
    "enkf",
    "fusion",
    "linalg",
    "make_filter",
]
