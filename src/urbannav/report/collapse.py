"""The paper's ENKF collapse, quantified: how fast the B1-B2 analysis drains the spread of a
state that no sensor observes.

In the paper's variant (Appendix B, Eqs. B1-B2: perturbed predicted measurements
``z^i = H x^i + v^i``, gain ``K = P_xz P_zz⁻¹`` from sample covariances, member innovations
``z − z^i``, Eq. 17) a state ``u`` that the measurement does not contain is still updated,
through its *sample* correlation with ``z``. For one scalar analysis the member update is
``u^i' = u^i + K_u (z − z^i)`` with ``K_u = c_uz / s_zz``, so the new sample variance is exactly

    s_uu' = s_uu − c_uz² / s_zz = s_uu (1 − ρ²),

where ρ is the sample correlation of ``u`` and ``z`` over the N members. For ``u`` independent
of ``z`` (and Gaussian), ``E[ρ²] = 1/(N−1)``: each scalar analysis multiplies the variance of an
unobserved state by about ``(1 − 1/(N−1))`` (a vector analysis of m components by about
``(1 − m/(N−1))``). With ``r`` scalar measurements per second the variance decays at the rate

    λ = r / (N − 1)   [1/s]        (test 1: AHRS 6 x 100 Hz + ADS 4 x 50 Hz + GPS 4 x 1 Hz
                                    = 804 per second, so λ ≈ 0.80 /s at N = 1000),

and against an effective process-noise growth ``q_eff`` (m²/s) of that state's variance the
spread settles where growth and depletion balance, ``q_eff = λ s_uu``:

    σ_eq = sqrt(q_eff (N − 1) / r).

The spread the ensemble loses is not error it loses: the mean's error keeps growing with the
true uncertainty, so the ensemble becomes overconfident and under-weights the position fixes
(GPS, LTE) when they arrive; the lost spread reappears as error of the mean. The functions here
give the prediction and measure the depletion in a filter-only run of the engine's own ENKF.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.filters import registry
from urbannav.measurement import MeasModel
from urbannav.sensors.suite import build_suite


def variance_factor(particles: int, scalars: int = 1) -> float:
    """Expected factor on an unobserved state's sample variance per analysis of ``scalars``
    components, ``1 − scalars/(N−1)``."""
    return 1.0 - scalars / (particles - 1.0)


def depletion_rate(scalars_per_s: float, particles: int) -> float:
    """Variance depletion rate ``λ = r/(N−1)`` (1/s) of an unobserved state."""
    return float(scalars_per_s) / (particles - 1.0)


def equilibrium_spread(q_eff: float, particles: int, scalars_per_s: float) -> float:
    """Spread ``sqrt(q_eff (N−1)/r)`` at which the depletion balances a variance growth
    ``q_eff`` (units² per second)."""
    return float(np.sqrt(q_eff * (particles - 1.0) / scalars_per_s))


class SensorRate(NamedTuple):
    name: str
    scalars: int  #: components per measurement
    rate_hz: float

    @property
    def per_s(self) -> float:
        return self.scalars * self.rate_hz


def scalar_rates(scenario) -> list[SensorRate]:
    """Scalar measurements per second fused by ``scenario``'s sensors (every arrival; one
    vision sensor's availability is not counted out, so this is an upper bound there)."""
    dt = scenario.montecarlo.dt_s
    return [
        SensorRate(i.name, len(i.idx), 1.0 / (i.schedule.period_steps * dt))
        for i in build_suite(scenario.sensors, scenario.montecarlo.dt_s)
    ]


def rate_table(scenarios: dict[str, object], particles: int) -> list[dict]:
    """Per test: scalars per second, of which the IMU's, λ and the factor by which the IMU
    raises λ (``r / (r − r_IMU)``)."""
    rows = []
    for name, s in scenarios.items():
        rates = scalar_rates(s)
        r = sum(x.per_s for x in rates)
        imu = sum(x.per_s for x in rates if x.name == "imu")
        rows.append(
            {
                "test": name,
                "scalars_per_s": r,
                "imu_scalars_per_s": imu,
                "rate_per_s": depletion_rate(r, particles),
                "imu_raises_rate_by": r / (r - imu) if imu else 1.0,
                "sensors": ", ".join(f"{x.name} {x.scalars}x{x.rate_hz:.3g} Hz" for x in rates),
            }
        )
    return rows


def measure_depletion(
    particles: int,
    *,
    observed: Sequence[int] = (2, 3, 4, 5, 6, 7),
    unobserved: int = 1,
    analyses: int = 20,
    repeats: int = 64,
    sigma: float = 0.5,
    seed: int = 0,
    kind: str = "enkf",
    dtype=None,
) -> dict[str, float]:
    """Filter-only run of the registry's ENKF (paper variant, no process noise, a static state):
    ``analyses`` vector analyses measuring the states ``observed`` (AHRS-like, ``len(observed)``
    scalars each), from an initial ensemble N(0, I_12). Returns the unobserved state's variance
    ratio (end / start, mean over ``repeats`` independent ensembles, with its standard error)
    against the prediction ``(1 − m/(N−1))^analyses``, the factor per scalar, and the
    depletion per scalar measured (``−log(ratio)/scalars``) and predicted (``1/(N−1)``)."""
    dtype = jnp.float64 if dtype is None else dtype
    est = registry.build(kind, {"particles": int(particles), "enkf_variant": "paper"})
    model = MeasModel(idx=tuple(int(i) for i in observed))
    m = len(observed)
    nx = 12
    x0 = jnp.zeros(nx, dtype)
    P0 = jnp.eye(nx, dtype=dtype)
    sig = jnp.full((m,), sigma, dtype)

    def one(key):
        k0, k1 = jax.random.split(key)
        st = est.init(k0, x0, P0, 0)

        def body(s, k):
            kz, ku = jax.random.split(k)
            z = sigma * jax.random.normal(kz, (m,), dtype)  # the truth is 0
            s2, _ = est.update(s, model, z, sig, True, None, ku)
            return s2, None

        end, _ = jax.lax.scan(body, st, jax.random.split(k1, analyses))
        return jnp.var(end.X[unobserved], ddof=1) / jnp.var(st.X[unobserved], ddof=1)

    keys = jax.random.split(jax.random.PRNGKey(seed), repeats)
    ratios = np.asarray(jax.jit(jax.vmap(one))(keys))  # (repeats,) s_uu(end) / s_uu(start)
    scalars = analyses * m
    mean, se = float(np.mean(ratios)), float(np.std(ratios, ddof=1) / np.sqrt(repeats))
    pred = variance_factor(particles)
    return {
        "particles": int(particles),
        "scalars_per_analysis": m,
        "scalars": scalars,
        "variance_ratio": mean,
        "variance_ratio_stderr": se,
        "predicted_variance_ratio": variance_factor(particles, m) ** analyses,
        "measured_factor": mean ** (1.0 / scalars),
        "predicted_factor": pred,
        "measured_rate_per_scalar": float(-np.log(mean) / scalars),
        "predicted_rate_per_scalar": 1.0 / (particles - 1.0),
        "stderr_rate_per_scalar": se / mean / scalars,
    }


def report_section(rows: list[dict], particles: int, measured: dict | None = None) -> str:
    """Markdown: the prediction, per test the scalar rate, λ and the IMU's share."""
    n1 = particles - 1
    lines = [
        "## The ENKF collapse, quantified",
        "",
        "In the paper's B1-B2 form each scalar analysis multiplies the variance of a state it "
        f"does not observe by about (1 - 1/(N-1)) = {1 - 1 / n1:.5f} at N = {particles}; with r "
        "scalar measurements per second the variance decays at lambda = r/(N-1), and against a "
        "variance growth q_eff (m^2/s) the spread settles at sqrt(q_eff (N-1)/r). The lost "
        "spread reappears as error of the mean (the ensemble becomes overconfident and "
        "under-weights GPS and LTE). Derivation: docs/paper-notes.md and "
        "`urbannav.report.collapse`.",
        "",
        "| test | scalars/s | of which IMU | lambda (1/s) at N = "
        f"{particles} | IMU raises lambda by | sensors |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['test']} | {r['scalars_per_s']:.0f} | {r['imu_scalars_per_s']:.0f} "
            f"| {r['rate_per_s']:.3f} | x{r['imu_raises_rate_by']:.2f} | {r['sensors']} |"
        )
    lines.append("")
    lines.append(
        "The IMU of tests 2-6 is read as a p, q, r measurement every step (docs/paper-notes.md, "
        "Sensors 4); that interpretation adds 300 scalars per second and raises the depletion "
        "rate by the factor shown (the paper may have used the IMU in the forecast instead)."
    )
    if measured:
        lines.append("")
        lines.append(
            f"Measured in a filter-only run of our ENKF (paper variant, N = "
            f"{measured['particles']}, an unobserved state, {measured['scalars_per_analysis']} "
            f"scalars per analysis): variance factor per scalar {measured['measured_factor']:.5f}"
            f" against the predicted {measured['predicted_factor']:.5f}."
        )
    lines.append("")
    return "\n".join(lines)
