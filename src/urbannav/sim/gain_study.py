"""Appendix B: how well the ensemble approximates the Kalman gain (Fig. B1).

For each ensemble size N, Monte Carlo runs of the closed loop with the ENKF (paper variant,
Eqs. B1-B2, delay compensation by cloning) record at every step the Frobenius norm of

    K_closed-form - K_ensemble,   K_closed-form = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹,

where P⁻ is the forecast ensemble's own sample covariance (Eq. 16, clones included) and R the
exact measurement covariance, and K_ensemble = P_xz P_zz⁻¹ from the perturbed predicted
measurements (Eqs. B1-B2). Sensors fused in the same step are stacked: the recorded value is
``sqrt(sum_s ||dK_s||_F^2)`` over the sensors fused at that step (0 where none is), averaged over
runs; ``||K_closed-form||_F`` is recorded the same way for scale. The choice of P⁻ (the
ensemble's own rather than an EKF's) is recorded in docs/paper-notes.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from urbannav.config import Scenario, scenario_from_dict
from urbannav.sim.closed_loop import make_chunk_runner
from urbannav.sim.model import build_model
from urbannav.sim.montecarlo import MICRO_BATCH, run_keys


def gain_study(
    base: Scenario,
    *,
    particles: Sequence[int],
    runs: int,
    duration_s: float | None = None,
    seed: int | None = None,
) -> dict:
    """Run the study; returns ``time_s (n,)``, ``error {N: (n,)}``, ``gain_norm {N: (n,)}``
    (run means per step) and ``runs``."""
    data = base.model_dump(mode="json", exclude_none=True)
    data["filter"].update(kind="enkf", delay_compensation=True, enkf_variant="paper")
    if duration_s is not None:
        data["montecarlo"]["duration_s"] = float(duration_s)
    data["montecarlo"]["runs"] = int(runs)
    seed = base.montecarlo.seed if seed is None else seed
    err: dict[int, np.ndarray] = {}
    norm: dict[int, np.ndarray] = {}
    time_s = None
    for n in particles:
        data["filter"]["particles"] = int(n)
        s = scenario_from_dict(data)
        model = build_model(s, record_gain=True)
        runner = make_chunk_runner(model, record_gain=True)
        e_sum = None
        k_sum = None
        for b0 in range(0, runs, MICRO_BATCH):
            rec = runner(model.arrays, run_keys(seed, b0, b0 + MICRO_BATCH))
            take = min(MICRO_BATCH, runs - b0)
            e = np.asarray(rec.gain_error)[:take].sum(axis=0)
            k = np.asarray(rec.gain_norm)[:take].sum(axis=0)
            e_sum = e if e_sum is None else e_sum + e
            k_sum = k if k_sum is None else k_sum + k
        err[int(n)] = e_sum / runs
        norm[int(n)] = k_sum / runs
        time_s = (np.arange(model.n_steps) + 1) * model.dt_s
    return {"time_s": time_s, "error": err, "gain_norm": norm, "runs": runs}
