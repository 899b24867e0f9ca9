"""``urbannav bench``: end-to-end closed-loop throughput, with peers on the same closed loop.

Ours: the engine of ``urbannav run`` (one compiled ``jit(vmap(run))`` per micro-batch of runs,
the micro-batches dispatched as ``sim.montecarlo.run_batches`` dispatches them: from
``dispatch_threads`` threads, ``$URBANNAV_THREADS``, default the usable CPUs; reported as
``dispatch_threads``) on the paper's test 1 (open space: AHRS every step, ADS every 2nd step, GPS
1 Hz delayed 0.1 s), timed after compilation: the ENKF over 16 runs (two micro-batches), the EKF
over 64 (eight). ENKF figure: particle-steps/s = members x runs x steps / s; EKF figure:
run-steps/s. The peers run one Python thread, as their users run them.

Peers, in the same process, on the same closed loop for a short slice (controller on the
estimate, truth RK4, AHRS/ADS measurements from the truth, then the filter): FilterPy's
``EnsembleKalmanFilter`` (its predict calls ``fx`` once per member) and Stone Soup's
``EnsemblePredictor`` + ``EnsembleUpdater`` (its transition gets the whole ensemble). Their model
is the same equations evaluated by NumPy (``dynamics.derivatives_numpy``; ``peer_model="jax"``
gives them our jitted JAX step instead). The slice has no GPS arrival (the
peers have no delay compensation); ours fuses everything test 1 has.
"""

from __future__ import annotations

import datetime
import platform
import statistics
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.config import Scenario, load_scenario
from urbannav.errors import InputError
from urbannav.report.paper_matrix import scenario_dir
from urbannav.sensors import acquisition as sm
from urbannav.sensors import noise as sn
from urbannav.sim.closed_loop import environment, make_chunk_runner
from urbannav.sim.montecarlo import MICRO_BATCH, dispatch_threads, run_batches, run_keys
from urbannav.sim.setup import build_model
from urbannav.vehicle import guidance, integrate
from urbannav.vehicle.dynamics import derivatives, derivatives_numpy
from urbannav.vehicle.params import aircraft

#: test 1 with the INS: an IMU (the catalogue's default part, every step) as its process input,
#: in place of the AHRS (a strapdown INS is its own attitude reference; fusing an AHRS as well
#: adds six scalar updates per step: measured x0.5 of the EKF's run-steps/s, docs/ins.md)
INS_SETS = ("sensors.imu6.type=inertial", "sensors.ahrs.enabled=false")


def _scenario(sets: list[str]) -> Scenario:
    return load_scenario(scenario_dir() / "test1.toml", sets)


def bench_ours(
    kind: str, *, runs: int, particles: int, steps: int, reps: int, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Median throughput of the engine for ``kind`` over ``reps`` timed calls (after warm-up);
    ``extra``: more ``--set`` overrides of test 1 (e.g. ``wind.turbulence=moderate``)."""
    dur = steps * 0.01
    s = _scenario(
        [
            f"filter.kind={kind}",
            f"filter.particles={particles}",
            f"montecarlo.duration_s={dur}",
            f"output.record_every_steps={steps}",
            *extra,
        ]
    )
    m = build_model(s)
    runner = make_chunk_runner(m)
    batches = max(1, -(-runs // MICRO_BATCH))
    starts = [b * MICRO_BATCH for b in range(batches)]
    t0 = time.perf_counter()
    jax.block_until_ready(runner(m.arrays, run_keys(1, 0, MICRO_BATCH)))
    compile_s = time.perf_counter() - t0
    threads = dispatch_threads()
    times = []
    for _ in range(reps):  # the micro-batches dispatched as the engine does (compute_runs)
        t0 = time.perf_counter()
        outs = run_batches(runner, m.arrays, starts, 1, threads=threads, first_alone=False)
        jax.block_until_ready(outs)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    n_runs = batches * MICRO_BATCH
    rs = n_runs * m.n_steps / med
    members = m.filt.estimator.members  # ensemble size; 0 for a mean-and-covariance filter
    return {
        "run_steps_per_s": rs,
        "particle_steps_per_s": rs * max(members, 1),
        "runs": n_runs,
        "steps": m.n_steps,
        "particles": members,
        "compile_and_first_call_s": compile_s,
        "times_s": times,
        "dtype": np.dtype(m.dtype).name,
        "dispatch_threads": threads,  # Python threads dispatching micro-batches ($URBANNAV_THREADS)
    }


class _PeerLoop:
    """The closed loop around a peer filter: our controller, truth RK4 and AHRS/ADS models."""

    def __init__(self, particles: int, peer_model: str = "numpy"):
        s = _scenario([f"filter.particles={particles}"])
        self.m = m = build_model(s)
        a = m.arrays
        p = a.params
        self.M = particles
        self.dt = m.dt_s
        self.x0 = np.asarray(a.x0, float)
        self.P0 = np.asarray(a.P0, float)
        self.Q = np.asarray(a.Q, float)
        self.sensors = [i for i in m.suite if i.type in ("ahrs", "ads")]
        if peer_model == "jax":
            self.step1 = jax.jit(lambda x, u: integrate.rk4_step(derivatives, x, u, m.dt_s, p))
            self.stepM = jax.jit(
                jax.vmap(
                    lambda x, u: integrate.rk4_step(derivatives, x, u, m.dt_s, p), (1, None), 1
                )
            )
        else:  # the same equations evaluated by NumPy, as the peers' users would write them
            p_np = aircraft(s.vehicle.params, **s.vehicle.overrides)

            def np_step(x, u):
                x, u = np.asarray(x, float), np.asarray(u, float)
                return integrate.rk4_step(derivatives_numpy, x, u, m.dt_s, p_np)

            self.step1 = np_step
            self.stepM = np_step  # component-wise code: a (12, M) ensemble is a batch
        self.ctrl = jax.jit(lambda k, xh: guidance.control(a.x_cmd[k], a.u_ff[k], a.K[k], xh, p))
        key = jax.random.PRNGKey(0)

        def meas(x, k):
            env = environment(a.city, x)
            out = []
            for inst in self.sensors:
                mm = sm.measure(inst, x, env, sn.acquisition_key(sn.sensor_key(key, inst.name), k))
                out.append((mm.z, sm.filter_sigma(inst, env)))
            return out

        self.meas = jax.jit(meas)

    def due(self, inst, k: int) -> bool:
        sch = inst.schedule
        return k >= sch.phase_steps and (k - sch.phase_steps) % sch.period_steps == 0

    def warm(self):
        x = jnp.asarray(self.x0)
        u = self.ctrl(0, x)
        self.step1(x, u)
        self.stepM(jnp.tile(x[:, None], (1, self.M)), u)
        self.meas(x, 1)


def bench_filterpy(loop: _PeerLoop, steps: int) -> float:
    """FilterPy EnsembleKalmanFilter in the closed loop: particle-steps/s (median of step pairs)."""
    from filterpy.kalman import EnsembleKalmanFilter  # deferred: filterpy

    u_box = {}

    def fx(x, dt):
        return np.asarray(loop.step1(x, u_box["u"]))

    enk = EnsembleKalmanFilter(
        x=loop.x0.copy(), P=loop.P0, dim_z=6, dt=loop.dt, N=loop.M, hx=lambda x: x, fx=fx
    )
    enk.Q = loop.Q
    loop.warm()
    x = loop.x0.copy()
    times = []
    for k in range(steps):
        t0 = time.perf_counter()
        u = loop.ctrl(k, jnp.asarray(enk.x))
        u_box["u"] = u
        x = np.asarray(loop.step1(jnp.asarray(x), u))
        ms = loop.meas(jnp.asarray(x), k + 1)
        enk.predict()
        for inst, (z, sig) in zip(loop.sensors, ms, strict=True):
            if not loop.due(inst, k + 1):
                continue
            idx = np.asarray(inst.idx)
            enk.hx, enk.dim_z, enk._mean_z = (lambda xx, i=idx: xx[i]), len(idx), np.zeros(len(idx))
            enk.update(np.asarray(z), R=np.diag(np.asarray(sig) ** 2))
        times.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(enk.x))
    pairs = [times[i] + times[i + 1] for i in range(0, len(times) - 1, 2)]
    return 2 * loop.M / statistics.median(pairs)


def bench_stonesoup(loop: _PeerLoop, steps: int) -> float:
    """Stone Soup ensemble predictor + updater in the closed loop: particle-steps/s."""
    from stonesoup.models.base import GaussianModel  # deferred: stonesoup
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.base import TransitionModel
    from stonesoup.predictor.ensemble import EnsemblePredictor
    from stonesoup.types.array import CovarianceMatrix, StateVector, StateVectors
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import EnsembleState, GaussianState
    from stonesoup.updater.ensemble import EnsembleUpdater

    rng = np.random.default_rng(0)
    cq = np.linalg.cholesky(loop.Q)
    u_box = {}

    class FixedWingRK4(GaussianModel, TransitionModel):
        """Our RK4 fixed-wing step applied to the whole ensemble (12, M)."""

        @property
        def ndim_state(self):
            return 12

        def covar(self, **kwargs):
            return CovarianceMatrix(loop.Q)

        def function(self, state, noise=False, **kwargs):
            out = np.asarray(loop.stepM(np.asarray(state.state_vector, float), u_box["u"]))
            if noise:
                out = out + cq @ rng.standard_normal(out.shape)
            return StateVectors(out)

    predictor = EnsemblePredictor(FixedWingRK4())
    t = datetime.datetime(2016, 1, 1)
    state = EnsembleState.from_gaussian_state(
        GaussianState(StateVector(loop.x0), CovarianceMatrix(loop.P0), timestamp=t), loop.M
    )
    loop.warm()
    x = loop.x0.copy()
    times = []
    for k in range(steps):
        t0 = time.perf_counter()
        xh = np.asarray(state.state_vector, float).mean(axis=1)
        u = loop.ctrl(k, jnp.asarray(xh))
        u_box["u"] = u
        x = np.asarray(loop.step1(jnp.asarray(x), u))
        ms = loop.meas(jnp.asarray(x), k + 1)
        t = t + datetime.timedelta(seconds=loop.dt)
        state = predictor.predict(state, timestamp=t)
        for inst, (z, sig) in zip(loop.sensors, ms, strict=True):
            if not loop.due(inst, k + 1):
                continue
            mm = LinearGaussian(
                ndim_state=12, mapping=tuple(inst.idx), noise_covar=np.diag(np.asarray(sig) ** 2)
            )
            det = Detection(StateVector(np.asarray(z)), timestamp=t, measurement_model=mm)
            state = EnsembleUpdater(mm).update(SingleHypothesis(state, det))
        times.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(state.state_vector, float)))
    pairs = [times[i] + times[i + 1] for i in range(0, len(times) - 1, 2)]
    return 2 * loop.M / statistics.median(pairs)


def run_bench(
    *,
    particles: int = 1000,
    enkf_runs: int = 16,
    ekf_runs: int = 64,
    steps: int = 400,
    reps: int = 3,
    peer_steps: int = 20,
    peers: bool = True,
    peer_model: str = "numpy",
    turbulence: bool = False,
) -> dict[str, Any]:
    """All figures of ``urbannav bench`` (see module docstring). ``turbulence``: also the EKF
    closed loop in moderate Dryden turbulence (``[wind] turbulence = "moderate"``) and the
    ratio of its time per run-step to still air's (issue 14: at most 1.10)."""
    dev = jax.devices()[0]
    out: dict[str, Any] = {
        "backend": jax.default_backend(),
        "device": getattr(dev, "device_kind", str(dev)),
        "machine": f"{platform.machine()} {jax.local_device_count()} device(s)",
        "jax": jax.__version__,
    }
    enkf = bench_ours("enkf", runs=enkf_runs, particles=particles, steps=steps, reps=reps)
    ekf = bench_ours("ekf", runs=ekf_runs, particles=particles, steps=steps, reps=reps)
    # the strapdown INS (issue 32) on the same flight, its IMU (100 Hz) in place of the AHRS:
    # propagated by the IMU, no aircraft model and no Jacobian of it
    ins = bench_ours(
        "ins", runs=ekf_runs, particles=particles, steps=steps, reps=reps, extra=INS_SETS
    )
    # the EKF on the INS's flight and sensors: the same truth (its IMU simulated, a process
    # input the EKF does not fuse), the AHRS kept (the model-based filter's attitude sensor), so
    # that the ratio to the INS is of the filters' costs
    ekf_imu = bench_ours(
        "ekf", runs=ekf_runs, particles=particles, steps=steps, reps=reps, extra=INS_SETS[:1]
    )
    out["enkf"] = enkf
    out["ekf"] = ekf
    out["ins"] = ins
    out["ekf_with_imu"] = ekf_imu
    out["ratio_ins_ekf_same_truth"] = ins["run_steps_per_s"] / ekf_imu["run_steps_per_s"]
    out["ours_enkf_particle_steps_per_s"] = enkf["particle_steps_per_s"]
    out["ours_ekf_run_steps_per_s"] = ekf["run_steps_per_s"]
    out["ours_ins_run_steps_per_s"] = ins["run_steps_per_s"]
    out["ratio_ins_ekf"] = ins["run_steps_per_s"] / ekf["run_steps_per_s"]
    if turbulence:
        out.update(bench_turbulence(runs=ekf_runs, steps=steps, reps=reps))
    if peers:
        try:
            # probed, not deferred: filterpy, stonesoup (the [bench] extra)
            import filterpy  # noqa: F401
            import stonesoup  # noqa: F401
        except ImportError:
            raise InputError(
                "the peers need FilterPy and Stone Soup: pip install -e '.[bench]' "
                "(or pass --no-peers)",
                field="bench",
            ) from None
        loop = _PeerLoop(particles, peer_model)
        out["peers_model"] = peer_model
        fp = bench_filterpy(loop, peer_steps)
        ss = bench_stonesoup(loop, max(peer_steps, 20))
        out["filterpy_particle_steps_per_s"] = fp
        out["stonesoup_particle_steps_per_s"] = ss
        out["ratio_filterpy"] = enkf["particle_steps_per_s"] / fp
        out["ratio_stonesoup"] = enkf["particle_steps_per_s"] / ss
    return out


def bench_turbulence(*, runs: int, steps: int, reps: int) -> dict[str, Any]:
    """The EKF closed loop of test 1 in still air and in moderate Dryden turbulence
    (``[wind] turbulence = "moderate"``), timed alternately (still, turbulent, still, ...) so
    that a shared machine's load falls on both alike: run-steps/s of each (medians) and the
    median over pairs of the time ratio turbulent / still (issue 14: at most 1.10), in wall
    time and in process CPU time (``turbulence_cpu_time_ratio``)."""
    base = ["filter.kind=ekf", f"montecarlo.duration_s={steps * 0.01}"]
    base.append(f"output.record_every_steps={steps}")
    turb = [*base, "wind.turbulence=moderate"]
    models = [build_model(_scenario(base)), build_model(_scenario(turb))]
    runners = [make_chunk_runner(m) for m in models]
    batches = max(1, -(-runs // MICRO_BATCH))
    keys = [run_keys(1, b * MICRO_BATCH, (b + 1) * MICRO_BATCH) for b in range(batches)]
    for m, r in zip(models, runners, strict=True):
        jax.block_until_ready(r(m.arrays, keys[0]))
    times: list[list[float]] = [[], []]
    cpu: list[list[float]] = [[], []]  # process CPU time (all threads): less load-sensitive
    for _ in range(reps):
        for i, (m, r) in enumerate(zip(models, runners, strict=True)):
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready([r(m.arrays, k) for k in keys])
            times[i].append(time.perf_counter() - t0)
            cpu[i].append(time.process_time() - c0)
    n = batches * MICRO_BATCH * models[0].n_steps
    ratios = [b / a for a, b in zip(times[0], times[1], strict=True)]
    cpu_ratios = [b / a for a, b in zip(cpu[0], cpu[1], strict=True)]
    return {
        "turbulence_still_run_steps_per_s": n / statistics.median(times[0]),
        "turbulence_run_steps_per_s": n / statistics.median(times[1]),
        "turbulence_time_ratio": statistics.median(ratios),
        "turbulence_cpu_time_ratio": statistics.median(cpu_ratios),
        "turbulence_times_s": times,
        "turbulence_cpu_times_s": cpu,
    }
