"""Monte Carlo metrics (Sec. V): RMS error over runs against time, RMS at the final time,
3-sigma bounds, NEES with its chi-square band.

Shapes: ``truth``, ``estimate``, ``std`` are ``(run, time, state)``.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from urbannav.states import ANGLE_STATES, STATE_INDEX, STATE_NAMES

_ANGLE_IDX = [STATE_INDEX[n] for n in ANGLE_STATES]


def estimation_error(truth: np.ndarray, estimate: np.ndarray) -> np.ndarray:
    """``estimate - truth`` with angle differences wrapped to (-pi, pi]."""
    e = np.asarray(estimate, float) - np.asarray(truth, float)
    w = np.angle(np.exp(1j * e[..., _ANGLE_IDX]))  # in [-pi, pi]
    e[..., _ANGLE_IDX] = np.where(w <= -np.pi, w + 2 * np.pi, w)  # -pi -> pi: (-pi, pi]
    return e


def rms_over_runs(err: np.ndarray) -> np.ndarray:
    """Root mean square over the run axis (axis 0): ``sqrt(mean_i e_i^2)``."""
    return np.sqrt(np.mean(np.square(err), axis=0))


def mean_sigma(std: np.ndarray) -> np.ndarray:
    """The filter's 1-sigma averaged (in the mean-square sense) over runs, ``(time, state)``."""
    return np.sqrt(np.mean(np.square(std), axis=0))


def nees_band(n_runs: int, dof: int = len(STATE_NAMES), prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` band of the run-averaged NEES: ``chi2(n_runs * dof) / n_runs``."""
    lo = stats.chi2.ppf((1 - prob) / 2, n_runs * dof) / n_runs
    hi = stats.chi2.ppf((1 + prob) / 2, n_runs * dof) / n_runs
    return float(lo), float(hi)


def fraction_in_band(values: np.ndarray, band: tuple[float, float]) -> float:
    """Share of ``values`` inside ``[lo, hi]``."""
    v = np.asarray(values)
    return float(np.mean((v >= band[0]) & (v <= band[1])))
