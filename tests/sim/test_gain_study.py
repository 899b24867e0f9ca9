"""Appendix B study: the gain error is recorded where sensors fuse, and shrinks with N at the
start (where every run begins from the same N(x0, P0) ensemble, Table 8)."""

from pathlib import Path

import numpy as np

from urbannav.config import load_scenario
from urbannav.sim.gain_study import gain_study

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"


def test_gain_error_recorded_and_falls_with_members():
    g = gain_study(load_scenario(PAPER / "test1.toml"), particles=(50, 800), runs=8, duration_s=0.3)
    assert g["time_s"].shape == (30,)
    e50, e800 = g["error"][50], g["error"][800]
    assert np.all(np.isfinite(e50)) and np.all(e50 > 0)  # AHRS fuses every step
    # sampling error of B1-B2 ~ 1/sqrt(N): 16x the members -> ~4x smaller early on
    ratio = float(np.mean(e50[:10]) / np.mean(e800[:10]))
    assert 2.0 < ratio < 8.0, ratio
    assert np.all(g["gain_norm"][800] > 0)
