"""Innovation gates (issue 33, item 1): the chi-square test of the NIS in the engine's fusion
(``sim.fusion.make_filter``), the same for every registered estimator.

Independent truth: on a linear-Gaussian system whose filter is exact (EKF, UKF) the NIS of
the first measurement of a run is chi-square with ``m`` degrees of freedom, so a gate of
false-alarm probability ``alpha`` rejects a fraction ``alpha`` of runs (band: 4 standard
errors of a binomial proportion); the thresholds against closed forms (``chi2_2``:
``-2 ln alpha``; one row: ``erfc(g / sqrt 2)``); a planted 30 m step is rejected from its first
step by every estimator, and fused without the gate.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.errors import InputError
from urbannav.filters import registry
from urbannav.sensors.suite import SensorConfig, build_suite, gate_threshold
from urbannav.sim.fusion import FusedSensor, make_filter

ROOT = Path(__file__).resolve().parents[2]
NX = 4  # (p_N, p_E, v_N, v_E)
DT = 0.1
F = np.block([[np.eye(2), DT * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
Q = np.diag([1e-4, 1e-4, 1e-2, 1e-2])
P0 = np.diag([4.0, 4.0, 1.0, 1.0])
SIG = np.array([1.5, 1.5])  # position fix, m


def _filter(kind, gated=True, **kw):
    sensor = FusedSensor("fix", (0, 1), 1, 0, 0, gated=gated)
    Fj = jnp.asarray(F)
    return make_filter(kind, step_fn=lambda x, u: Fj @ x, Q=Q, sensors=(sensor,), **kw)


def _overrides(kind):
    return {"particles": 200} if kind == "enkf" else {}


def test_thresholds_against_closed_forms():
    for alpha in (0.2, 0.05, 1e-3):
        assert gate_threshold(None, alpha, 2) == pytest.approx(-2 * math.log(alpha), rel=1e-12)
    assert gate_threshold(5.0, None, 4) == 25.0
    assert gate_threshold(None, None, 3) == math.inf
    # the built instance carries the threshold of its rows (GPS: x_N, x_E, h, V_T)
    (inst,) = build_suite([SensorConfig(name="gps", type="gps", gate_probability=0.01)], 0.01)
    assert inst.m == 4
    # chi2_4 survival: exp(-x/2) (1 + x/2)
    x = inst.gate_nis
    assert math.exp(-x / 2) * (1 + x / 2) == pytest.approx(0.01, rel=1e-9)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"gate_sigma": 0.0}, "gate_sigma"),
        ({"gate_sigma": float("nan")}, "gate_sigma"),
        ({"gate_probability": 1.0}, "gate_probability"),
        ({"gate_probability": 0.0}, "gate_probability"),
        ({"gate_sigma": 5.0, "gate_probability": 0.01}, "gate_probability"),
    ],
)
def test_bad_gates_name_the_field(kw, field):
    with pytest.raises(InputError) as e:
        build_suite([SensorConfig(name="gps", type="gps", **kw)], 0.01)
    assert e.value.field == f"sensors.gps.{field}"


def _first_fix_rejections(kind, gamma, runs, seed=0):
    """Fraction of runs whose first measurement (after one predict) the gate rejects."""
    f = _filter(kind, **_overrides(kind))
    sig = jnp.asarray(SIG)
    L0, Lq = np.linalg.cholesky(P0), np.linalg.cholesky(Q)

    def one(key):
        k0, k1, k2, k3, k4 = jax.random.split(key, 5)
        x_true = jnp.asarray(L0) @ jax.random.normal(k0, (NX,))
        x1 = jnp.asarray(F) @ x_true + jnp.asarray(Lq) @ jax.random.normal(k1, (NX,))
        z = x1[:2] + sig * jax.random.normal(k2, (2,))
        # the engine's convention (Sec. III.E): the estimate drawn from N(x_true, P0)
        fs = f.init(k3, x_true, jnp.asarray(P0))
        _, info = f.step(fs, jnp.zeros(1), 1, ((z, sig, True),), k4, gates=jnp.asarray([gamma]))
        return info.rejected[0], info.nis[0]

    keys = jax.random.split(jax.random.PRNGKey(seed), runs)
    rej, nis = jax.jit(jax.vmap(one))(keys)
    assert np.all(np.isfinite(np.asarray(nis)))
    return float(np.mean(np.asarray(rej)))


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_false_alarm_rate_of_a_consistent_filter(kind):
    """Both forms: ``gate_probability`` (alpha = 0.05) and ``gate_sigma`` (here on the NIS of
    two rows: P(chi2_2 > g^2) = exp(-g^2 / 2), g = 2)."""
    runs = 6000
    for gamma, alpha in ((gate_threshold(None, 0.05, 2), 0.05), (4.0, math.exp(-2.0))):
        rate = _first_fix_rejections(kind, gamma, runs)
        se = math.sqrt(alpha * (1 - alpha) / runs)
        assert abs(rate - alpha) < 4 * se, (kind, gamma, rate, alpha, se)


def _step_run(kind, gated, runs=16, n=40, k_step=20, bias_m=30.0):
    """``runs`` runs of ``n`` steps; from step ``k_step`` on the fix carries ``bias_m`` in x_N.
    Returns (rejected (runs, n), x_N estimate (runs, n), x_N truth (runs, n))."""
    f = _filter(kind, gated=gated, **_overrides(kind))
    sig = jnp.asarray(SIG)
    gates = jnp.asarray([gate_threshold(5.0, None, 2)]) if gated else None
    L0, Lq = jnp.asarray(np.linalg.cholesky(P0)), jnp.asarray(np.linalg.cholesky(Q))
    Fj = jnp.asarray(F)

    def one(key):
        k0, k1, kf = jax.random.split(key, 3)
        x = L0 @ jax.random.normal(k0, (NX,))
        fs = f.init(k1, x, jnp.asarray(P0))

        def body(c, k):
            x, fs = c
            kk = jax.random.fold_in(kf, k)
            ka, kb, kc = jax.random.split(kk, 3)
            x = Fj @ x + Lq @ jax.random.normal(ka, (NX,))
            z = x[:2] + sig * jax.random.normal(kb, (2,))
            z = z.at[0].add(jnp.where(k >= k_step, bias_m, 0.0))
            fs, info = f.step(fs, jnp.zeros(1), k, ((z, sig, True),), kc, gates=gates)
            rej = info.rejected[0] if gated else jnp.zeros((), bool)
            return (x, fs), (rej, info.mean[0], x[0])

        _, out = jax.lax.scan(body, (x, fs), jnp.arange(1, n + 1))
        return out

    keys = jax.random.split(jax.random.PRNGKey(7), runs)
    return [np.asarray(a) for a in jax.jit(jax.vmap(one))(keys)]


@pytest.mark.parametrize(
    "kind", [k for k in registry.kinds() if not registry.build(k).process_input]
)
def test_a_planted_step_is_rejected_from_its_first_step(kind):
    """Every registered estimator: a 30 m step (20 sigma) in one axis of the fix is rejected
    at its first step and after; before it nothing is rejected (false-alarm probability
    exp(-12.5) per fix); without the gate the estimate follows the step."""
    n, k_step = 40, 20
    rej, est, truth = _step_run(kind, gated=True, n=n, k_step=k_step)
    first = k_step - 1  # row of step k_step (steps 1..n)
    assert not rej[:, :first].any(), (kind, np.argwhere(rej[:, :first]))
    assert rej[:, first:].all(), (kind, np.argwhere(~rej[:, first:]))
    err_gated = np.abs(est[:, -1] - truth[:, -1])
    assert err_gated.max() < 6.0, (kind, err_gated)  # drifts on its prediction only
    _, est_u, truth_u = _step_run(kind, gated=False, n=n, k_step=k_step)
    assert np.abs(est_u[:, -1] - truth_u[:, -1]).min() > 15.0, kind  # pulled by the step


def test_engine_records_the_gate_and_shares_one_program(runners):
    """The closed loop: per sensor the gate's counts on the recording grid (tested equals
    the sensor's fusions, rejected never more); another gate value is the same compiled
    structure (the threshold is a traced input), no gate is another."""
    from urbannav.config import load_scenario
    from urbannav.sim.runners import structure_key
    from urbannav.sim.setup import build_model
    from urbannav.sweeps.point import run_study

    base = ["montecarlo.duration_s=3", "montecarlo.runs=2", "output.record_every_steps=50"]
    path = ROOT / "scenarios" / "paper" / "test1.toml"
    s = load_scenario(path, [*base, "sensors.gps.gate_probability=0.3"])
    ds = run_study(s, cache=runners)
    tested, rejected = ds.gate_tested.values, ds.gate_rejected.values  # (run, time, sensor)
    assert tested.shape == (2, ds.sizes["time"], ds.sizes["sensor"])
    np.testing.assert_array_equal(tested[:, -1, :], ds.nis_count.values)
    assert np.all(np.diff(tested, axis=1) >= 0) and np.all(rejected <= tested)
    gps = list(ds.sensor.values).index("gps")
    assert tested[:, -1, gps].min() >= 2  # 1 Hz over 3 s
    others = [i for i in range(ds.sizes["sensor"]) if i != gps]
    assert not rejected[:, :, others].any()  # ungated sensors are never rejected
    s2 = load_scenario(path, [*base, "sensors.gps.gate_sigma=3.0"])
    s0 = load_scenario(path, base)
    assert structure_key(build_model(s2)) == structure_key(build_model(s))
    assert structure_key(build_model(s0)) != structure_key(build_model(s))
    assert build_model(s0).arrays.gates is None


def test_a_sweep_stores_each_gated_sensors_counts(runners, tmp_path):
    """A sweep keeps a gated sensor's counts as ``<sensor>_gate_tested`` and
    ``<sensor>_gate_rejected`` (axes, run, time), equal to what each point records alone (the
    point run's ``gate_tested`` / ``gate_rejected`` at that sensor), on the engine's path
    (``urbannav.sweep`` -> tasks -> runner); an ungated sensor has none."""
    import urbannav
    from urbannav.config import load_scenario
    from urbannav.sweeps.point import run_study

    path = ROOT / "scenarios" / "paper" / "test1.toml"
    base = ["montecarlo.duration_s=3", "output.record_every_steps=50"]
    values = [0.3, 0.9]
    study = {
        "name": "gates",
        "base": str(path),
        "runs": 2,
        "set": base,
        "axes": [{"name": "alpha", "path": "sensors.gps.gate_probability", "values": values}],
    }
    ds = urbannav.sweep(study, out_dir=tmp_path / "sweep")
    assert "ahrs_gate_tested" not in ds and "gate_tested" not in ds
    rejected_any = 0
    for i, a in enumerate(values):
        alone = run_study(
            load_scenario(path, [*base, "montecarlo.runs=2", f"sensors.gps.gate_probability={a}"]),
            cache=runners,
        )
        gps = list(alone.sensor.values).index("gps")
        for c in ("tested", "rejected"):
            np.testing.assert_array_equal(
                ds[f"gps_gate_{c}"].values[i], alone[f"gate_{c}"].values[:, :, gps], err_msg=c
            )
        rejected_any += int(alone.gate_rejected.values[:, -1, gps].sum())
    assert rejected_any > 0  # the gates did reject something: the counts are not all zero
