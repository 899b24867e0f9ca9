"""The paper's published numbers that the reproduction is compared with (Tables 9 and 10).

RMS position error at t = 20 s over 500 Monte Carlo runs, (x_N, x_E) in metres, for the three
filter columns: EKF without delay, EKF with delay (state augmentation), ENKF with delay.
"""

from __future__ import annotations

#: Filter columns of Tables 9-10: name -> (filter kind, delay_compensation)
COLUMNS: dict[str, tuple[str, bool]] = {
    "ekf_no_delay": ("ekf", False),
    "ekf_delay": ("ekf", True),
    "enkf_delay": ("enkf", True),
}
COLUMN_TITLES = {
    "ekf_no_delay": "EKF (no delay)",
    "ekf_delay": "EKF (delay)",
    "enkf_delay": "ENKF (delay)",
    # brackets beside the paper's ENKF (not columns of the paper; paper scale only)
    "enkf_exact_r": "ENKF exact-R (delay)",
    "enkf_localized": "ENKF localised (delay)",
    "enkf_exact_r_localized": "ENKF exact-R + localised (delay)",
    "ukf_delay": "UKF (delay)",
}
#: The paper's column that a bracket column is compared with (its "paper" value in the tables).
COMPARED_WITH = {
    "enkf_exact_r": "enkf_delay",
    "enkf_localized": "enkf_delay",
    "enkf_exact_r_localized": "enkf_delay",
    "ukf_delay": "enkf_delay",
}

#: Table 9 (open space) and Table 10 (canyons): test -> column -> (x_N, x_E) RMS in m.
PUBLISHED_RMS: dict[str, dict[str, tuple[float, float]]] = {
    "test1": {"ekf_no_delay": (0.67, 1.23), "ekf_delay": (0.66, 1.24), "enkf_delay": (0.67, 1.32)},
    "test2": {"ekf_no_delay": (0.64, 1.25), "ekf_delay": (0.71, 1.19), "enkf_delay": (0.68, 1.35)},
    "test3": {"ekf_no_delay": (0.89, 1.73), "ekf_delay": (0.92, 1.79), "enkf_delay": (0.74, 1.93)},
    "test4": {"ekf_no_delay": (0.98, 1.88), "ekf_delay": (1.01, 2.06), "enkf_delay": (0.78, 2.21)},
}
TABLE_OF_TEST = {"test1": 9, "test2": 9, "test3": 10, "test4": 10}
ENVIRONMENT_TITLES = {
    "test1": "Open space (no LTE)",
    "test2": "Open space",
    "test3": "High canyon (vision-OF)",
    "test4": "Low canyon (vision-OF/no GPS)",
    "test5": "Sinusoid up from 75 m (realistic city)",
    "test6": "Sinusoid down from 75 m (realistic city)",
    "constant75": "Constant 75 m (realistic city, Fig. 17 reference)",
}
#: Appendix B: ensemble sizes and runs of the gain-approximation study (Fig. B1).
APPENDIX_B_PARTICLES = (500, 1000, 5000, 10000)
APPENDIX_B_RUNS = 100
