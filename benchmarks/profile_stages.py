"""Profile of the closed-loop step by stage, each stage timed in isolation on the engine's own code.

The model is the one ``urbannav bench`` times: the paper's test 1 (open space, AHRS every step,
ADS every 2nd, GPS at 1 Hz delayed 0.1 s, so one clone slot), float32, ``runs`` runs under
``vmap`` (default 8, the engine's micro-batch). Every stage is one ``jit(vmap(scan))`` over
``steps`` steps whose carry feeds the stage's output back into its input (so nothing is hoisted
out of the loop), timed after compilation with ``block_until_ready``; the figure is the minimum
and the median over ``reps`` calls, in microseconds per run-step (EKF) or nanoseconds per
particle-step (ENKF: run-steps x members), plus the process CPU time (all threads), which a
shared machine disturbs less than the wall clock.

Stages that do not happen every step are timed per call and amortised by their rate (ADS 1/2,
GPS 1/100, clone + release 1/100, recording 1/record_every), the "per step" column. The sum of
the stages is printed next to the end-to-end engine (``make_chunk_runner``, what ``urbannav
bench`` times); the difference is what the stages do not cover (the scan and the
``lax.cond`` plumbing, the NIS sums).

``--baseline`` also times the EKF stages as they were before: the Jacobian by ``jax.jacfwd``
of the looped RK4 (before ``vehicle.linearise``), the same with forward-mode AD pushed through
the polynomial ``sincos`` (before issue 16; traced with ``dynamics.sincos.fun``, the function
without its custom JVP), and the batch Cholesky update (``ekf.build(sequential=False)``).

    python benchmarks/profile_stages.py [--filter ekf|enkf|both] [--runs 8] [--particles 1000]
        [--steps 200] [--reps 5] [--baseline] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import statistics
import sys
import time

import jax
import jax.numpy as jnp

from urbannav.bench import _scenario
from urbannav.filters import enkf as enkf_mod
from urbannav.sensors import acquisition as smodels
from urbannav.sensors import delay_line, stage
from urbannav.sensors import noise as snoise
from urbannav.sim.closed_loop import _nees, environment, make_chunk_runner, make_truth_step
from urbannav.sim.fusion import make_filter
from urbannav.sim.montecarlo import run_keys
from urbannav.sim.setup import build_model
from urbannav.vehicle import dynamics, guidance


def _timer(fn, args, reps):
    """(min wall, median wall, min process CPU) seconds of ``fn(*args)`` after one warm call."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    wall, cpu = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), statistics.median(wall), min(cpu), compile_s


def _looped(body, steps):
    """``jit(vmap(run))`` with ``run(c) = scan(body, c, k = 1..steps)``."""

    def run(c):
        def b(c, k):
            return body(c, k), None

        return jax.lax.scan(b, c, jnp.arange(1, steps + 1, dtype=jnp.int32))[0]

    return jax.jit(jax.vmap(run))


@contextlib.contextmanager
def _plain_ad_sincos():
    """Trace with the ``sincos`` of before issue 16 (AD through the polynomial kernels)."""
    fast = dynamics.sincos
    dynamics.sincos = getattr(fast, "fun", fast)
    try:
        yield
    finally:
        dynamics.sincos = fast


def _model(kind: str, particles: int, steps: int):
    s = _scenario(
        [
            f"filter.kind={kind}",
            f"filter.particles={particles}",
            f"montecarlo.duration_s={steps * 0.01}",
            "output.record_every_steps=10",
        ]
    )
    return build_model(s)


def _filter_like(m, **overrides):
    """The model's filter rebuilt with estimator overrides (same sensors, mode and options)."""
    from urbannav.sim.fusion import FusedSensor

    f = m.filt
    sensors = tuple(
        FusedSensor(
            i.name, tuple(i.idx), s.period_steps, s.phase_steps, s.delay_steps, i.meas_model()
        )
        for i, s in zip(m.suite, m.schedules, strict=True)
    )
    step_fn, ens = _step_fns(m)
    return make_filter(
        f.kind,
        step_fn=step_fn,
        ensemble_step_fn=ens,
        Q=m.arrays.Q,
        sensors=sensors,
        mode=f.mode,
        options=f.options,
        **overrides,
    )


def _step_fns(m):
    """The engine's own process steps for ``m`` (``sim.setup.process_steps``)."""
    from urbannav.sim.setup import process_steps

    return process_steps(m.arrays.params, m.dt_s)


def profile(kind: str, *, runs: int, particles: int, steps: int, reps: int, baseline: bool):
    """Rows ``(stage, per_call_us_min, every_n_steps, per_step_us_min, per_step_us_med, cpu)``."""
    m = _model(kind, particles, steps)
    a = m.arrays
    filt = m.filt
    est = filt.estimator
    suite = m.suite
    dt = m.dtype
    keys = run_keys(1, 0, runs)
    k_f = jax.random.PRNGKey(7)
    fs0 = jax.vmap(lambda k: filt.init(k, a.x0, a.P0))(keys)
    fs0 = jax.vmap(lambda f: est.clone(f, 0))(fs0) if filt.n_slots else fs0
    x0 = jnp.tile(a.x0, (runs, 1))
    truth_step = make_truth_step(m)
    q_sd = jnp.sqrt(a.Q_truth)
    rows = []

    def add(name, fn, args, every=1, in_sum=True):
        wmin, wmed, cmin, comp = _timer(fn, args, reps)
        per = 1e6 / (runs * steps)
        rows.append(
            {
                "stage": name,
                "every_steps": every,
                "per_call_us": wmin * per,
                "per_step_us_min": wmin * per / every,
                "per_step_us_median": wmed * per / every,
                "per_step_cpu_us_min": cmin * per / every,
                "compile_s": comp,
                "in_sum": in_sum,
            }
        )
        print(f"  {name:<34s} {wmin * per / every:9.3f} us/run-step", file=sys.stderr)

    # --- engine stages shared by every estimator -------------------------------------------
    def controller(x, k):
        u = guidance.control(a.x_cmd[k], a.u_ff[k], a.K[k], x, a.params)
        return x.at[0].add(1e-12 * u[0])

    add("controller (Eq. 3)", _looped(controller, steps), (x0,))

    def truth(x, k):
        return truth_step(
            x, a.u_ff[k], None, jax.random.fold_in(k_f, k), params=a.params, q_sd=q_sd
        )

    add("truth RK4", _looped(truth, steps), (x0,))

    def env_stage(x, k):
        e = environment(a.city, x)
        return x.at[0].add(1e-12 * e.wall_left_m.astype(x.dtype) + 1e-12 * e.alt_class)

    add("environment queries", _looped(env_stage, steps), (x0,))

    lines0 = tuple(delay_line.empty(s, i.m, dt) for i, s in zip(suite, m.schedules, strict=True))

    def sensors(c, k):
        x, lines = c
        e = environment(a.city, x)
        out, acc = [], 0.0
        for i, (inst, sch) in enumerate(zip(suite, m.schedules, strict=True)):
            sk = snoise.sensor_key(k_f, inst.name)
            npar, fpar = a.noise[i]
            line, arr, _ = stage.sense(inst, sch, lines[i], k, sk, x, e, dt, npar, fpar)
            acc = acc + jnp.sum(arr.z)
            out.append(line)
        return x.at[0].add(1e-12 * acc), tuple(out)

    add(
        "sensors (draws + delay lines)",
        _looped(sensors, steps),
        ((x0, jax.vmap(lambda _: lines0)(x0)),),
    )

    def record(c, k):
        x, f = c
        xm, P = filt.mean_cov(f)
        e = environment(a.city, x)
        av = jnp.stack([smodels.available(i, e) for i in suite])
        sd = jnp.sqrt(jnp.clip(jnp.diag(P), 0))
        ne = _nees(xm, P, x)
        return x.at[0].add(1e-12 * (ne + sd[0] + av[0])), f

    add("recording (snapshot)", _looped(record, steps), ((x0, fs0),), every=m.record_every)

    # --- estimator stages ------------------------------------------------------------------
    step_fn, ens_fn = _step_fns(m)
    u0 = a.u_ff[0]
    if est.ensemble_step:
        M = particles
        nx = a.x0.shape[0]
        Qd = jnp.diag(a.Q)

        def rk4_ens(f, k):
            X = f.X
            return f._replace(X=X.at[:nx].set(jax.vmap(ens_fn, (1, None), 1)(X[:nx], u0)))

        add("ENKF forecast: RK4 (members)", _looped(rk4_ens, steps), (fs0,), in_sum=False)

        def pnoise(f, k):
            W = enkf_mod.process_noise(jax.random.fold_in(k_f, k), Qd, nx, M, dt)
            return f._replace(X=f.X.at[:nx].add(1e-6 * W))

        add("ENKF process noise draws", _looped(pnoise, steps), (fs0,), in_sum=False)
        for inst, sch in zip(suite, m.schedules, strict=True):
            sig = smodels.filter_sigma(inst, environment(a.city, a.x0), dt)
            m_ = len(inst.idx)

            def perturb(f, k, sig=sig, m_=m_):
                V = enkf_mod._perturbations(
                    jax.random.fold_in(k_f, k), jnp.diag(sig**2), sig, M, dt
                )
                return f._replace(X=f.X.at[:m_].add(1e-6 * V))

            add(
                f"perturbations {inst.name}",
                _looped(perturb, steps),
                (fs0,),
                every=sch.period_steps,
                in_sum=False,
            )
    else:
        nx = a.x0.shape[0]

        def jac(f, k):
            F = jax.jacfwd(lambda xx: step_fn(xx, u0))(f.x[:nx])
            return f._replace(x=f.x.at[:nx].add(1e-9 * jnp.sum(F, axis=1)))

        add("EKF Jacobian F of the RK4 step", _looped(jac, steps), (fs0,), in_sum=False)
        if baseline:
            from urbannav.vehicle import integrate

            def jac_ad(f, k):  # jacfwd pushed through the looped RK4 (before vehicle.linearise)
                F = jax.jacfwd(
                    lambda xx: integrate.rk4_step_looped(
                        dynamics.derivatives, xx, u0, m.dt_s, a.params
                    )
                )(f.x[:nx])
                return f._replace(x=f.x.at[:nx].add(1e-9 * jnp.sum(F, axis=1)))

            add("  before: F by jacfwd of the RK4", _looped(jac_ad, steps), (fs0,), in_sum=False)
            with _plain_ad_sincos():
                add(
                    "  before: jacfwd, AD through sincos",
                    _looped(jac_ad, steps),
                    (fs0,),
                    in_sum=False,
                )
        F0 = jax.jacfwd(lambda xx: step_fn(xx, u0))(a.x0)

        def covprop(f, k):  # the covariance part of ekf.predict, with a fixed F
            from urbannav.filters import linalg

            P = f.P
            P = P.at[:nx, :].set(F0 @ P[:nx, :])
            P = P.at[:, :nx].set(P[:, :nx] @ F0.T)
            P = P.at[:nx, :nx].add(a.Q)
            return f._replace(P=linalg.symmetrise(P))

        add("EKF covariance propagation", _looped(covprop, steps), (fs0,), in_sum=False)

    def predict(f, k):
        return est.predict(
            f, u0, ens_fn if est.ensemble_step else step_fn, a.Q, jax.random.fold_in(k_f, k)
        )

    add(f"{kind.upper()} predict (whole)", _looped(predict, steps), (fs0,))

    def updates(e_):
        out = []
        for i, (inst, sch) in enumerate(zip(suite, m.schedules, strict=True)):
            slot = filt.slot_offsets[i] if sch.delay_steps else None
            sig = smodels.filter_sigma(inst, environment(a.city, a.x0), dt)
            mm = inst.meas_model()

            def upd(f, k, slot=slot, sig=sig, mm=mm, inst=inst):
                x = e_.mean_std(f)[0]
                z = x[jnp.asarray(inst.idx)] + 0.01
                out, _ = e_.update(f, mm, z, sig, True, slot, jax.random.fold_in(k_f, k))
                return out

            out.append((inst.name, upd, sch))
        return out

    for name, upd, sch in updates(est):
        add(f"analysis {name}", _looped(upd, steps), (fs0,), every=sch.period_steps)
    if baseline and not est.ensemble_step:
        old = _filter_like(m, sequential=False).estimator
        for name, upd, sch in updates(old):
            add(
                f"  before: batch analysis {name}",
                _looped(upd, steps),
                (fs0,),
                every=sch.period_steps,
                in_sum=False,
            )
    if filt.n_slots:

        def cl(f, k):
            return est.release(est.clone(f, 0), 0)

        gps = [s for s in m.schedules if s.delay_steps]
        add("clone + release", _looped(cl, steps), (fs0,), every=gps[0].period_steps if gps else 1)

    def fstep(f, k):
        arr = tuple(
            (
                est.mean_std(f)[0][jnp.asarray(i.idx)] + 0.01,
                jnp.full((i.m,), 1.0, dt),
                jnp.asarray(True),
            )
            for i in suite
        )
        return filt.step(f, u0, k, arr, jax.random.fold_in(k_f, k))[0]

    add("filter step (fusion.make_filter)", _looped(fstep, steps), (fs0,), in_sum=False)
    runner = make_chunk_runner(m)
    add("END TO END (engine runner)", lambda k: runner(a, k), (keys,), in_sum=False)
    return m, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--filter", default="both", choices=("ekf", "enkf", "both"))
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--baseline", action="store_true")
    ap.add_argument("--json", action="store_true")
    o = ap.parse_args(argv)
    kinds = ("ekf", "enkf") if o.filter == "both" else (o.filter,)
    out = {
        "backend": jax.default_backend(),
        "device": str(jax.devices()[0].device_kind),
        "machine": f"{platform.machine()} {platform.node()}",
        "jax": jax.__version__,
        "runs": o.runs,
        "steps": o.steps,
        "particles": o.particles,
    }
    for kind in kinds:
        print(f"{kind}:", file=sys.stderr)
        m, rows = profile(
            kind,
            runs=o.runs,
            particles=o.particles,
            steps=o.steps,
            reps=o.reps,
            baseline=o.baseline,
        )
        out[kind] = rows
        out[f"{kind}_members"] = m.filt.estimator.members
    if o.json:
        print(json.dumps(out, indent=2))
        return
    for kind in kinds:
        rows = out[kind]
        members = out[f"{kind}_members"]
        div, unit = (members / 1e3, "ns/particle-step") if members else (1.0, "us/run-step")
        print(f"\n{kind.upper()} ({o.runs} runs x {o.steps} steps, {out['backend']}), {unit}:")
        print(f"{'stage':<36s} {'every':>5s} {'min':>9s} {'median':>9s} {'cpu min':>9s}")
        total = total_cpu = 0.0
        for r in rows:
            if r["in_sum"]:
                total += r["per_step_us_min"]
                total_cpu += r["per_step_cpu_us_min"]
            print(
                f"{r['stage']:<36s} {r['every_steps']:>5d} {r['per_step_us_min'] / div:9.3f} "
                f"{r['per_step_us_median'] / div:9.3f} {r['per_step_cpu_us_min'] / div:9.3f}"
            )
        print(
            f"{'sum of the stages in the step':<36s} {'':>5s} {total / div:9.3f} {'':>9s} "
            f"{total_cpu / div:9.3f}"
        )
        e2e = rows[-1]
        what = "particle-steps/s" if members else "run-steps/s"
        per = max(members, 1)
        print(
            f"end to end: {1e6 / e2e['per_step_us_min'] * per:.3g} {what} (wall min), "
            f"{1e6 / e2e['per_step_cpu_us_min'] * per:.3g} (process CPU min)"
        )


if __name__ == "__main__":
    main()
