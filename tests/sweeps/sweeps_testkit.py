"""Helpers of the sweep tests: a tiny study over the low-canyon scenario (EKF, quick)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "scenarios" / "paper" / "test4.toml"


def study_text(runs: int = 6, chunk: int = 2, extra: str = "", sets: str = "") -> str:
    """A study of 2 x 1 points: the EKF's process noise crossed with an LTE axis that pairs
    rate, delay and phase; 0.5 s of flight; both points share one compiled program."""
    return f"""
name = "tiny"
base = "{BASE}"
runs = {runs}
seed = 11
chunk_runs = {chunk}
set = ["montecarlo.duration_s=0.5", "output.record_every_steps=10"{sets}]

[[axes]]
name = "q"
path = "filter.process_noise"
values = [1e-4, 1e-3]

[[axes]]
name = "lte"
paths = ["sensors.lte.rate_hz", "sensors.lte.delay_s", "sensors.lte.phase_s"]
values = [[0.25, 4.0, 0.2]]
labels = ["paper"]
{extra}
"""
