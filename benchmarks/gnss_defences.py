"""What each GNSS defence costs a closed loop (issue 33, "speed"): the canyon example with
reflections (``scenarios/examples/gnss_canyon.toml``, loose coupling, EKF) without defences,
with an innovation gate on the receiver, with 3D-mapping-aided NLOS exclusion, with RAIM FDE,
with both, and with shadow matching fused with the fix, same runs.

Prints per variant the first call (trace, compile, run) and the warm execution of one chunk of
runs (median of ``--repeats``, variants interleaved so that a shared machine's load hits all
alike): wall clock and process CPU time, and their ratios to the undefended receiver. The
options within one defence are traced (a study over ``nlos_mitigation`` values or gate sizes
compiles once); each defence switched on is another structure, compiled once.

    python benchmarks/gnss_defences.py [--runs 8] [--repeats 3] [--duration 10]
        [--variants shadow_matching,raim]  (only those, with the undefended reference)
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

VARIANTS = {
    "no defence": {},
    "gate_sigma = 5": {"sensors.gnss.gate_sigma": 5.0},
    "3dma-exclude": {"sensors.gnss.nlos_mitigation": "3dma-exclude"},
    "raim": {"sensors.gnss.raim": True},
    "3dma-exclude + raim": {"sensors.gnss.nlos_mitigation": "3dma-exclude",
                            "sensors.gnss.raim": True},
    "shadow_matching": {"sensors.gnss.shadow_matching": True},
}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--variants", default="", help='comma-separated names (and "no defence")')
    args = ap.parse_args()
    if args.variants:
        pick = {"no defence", *(v.strip() for v in args.variants.split(","))}
        for name in [n for n in VARIANTS if n not in pick]:
            del VARIANTS[name]
    import jax

    from urbannav.config import apply_overrides, read_toml, scenario_from_dict
    from urbannav.sim.closed_loop import make_chunk_runner
    from urbannav.sim.montecarlo import run_keys
    from urbannav.sim.setup import build_model

    base = Path(__file__).resolve().parents[1] / "scenarios" / "examples" / "gnss_canyon.toml"
    raw = read_toml(base)
    keys = run_keys(2016, 0, args.runs)
    runners, first_s = {}, {}
    for name, over in VARIANTS.items():
        s = scenario_from_dict(
            apply_overrides(raw, {**over, "montecarlo.duration_s": args.duration})
        )
        model = build_model(s)
        runner = make_chunk_runner(model)
        t0 = time.perf_counter()
        jax.block_until_ready(runner(model.arrays, keys))
        first_s[name] = time.perf_counter() - t0
        runners[name] = (runner, model)
    walls = {n: [] for n in VARIANTS}
    cpus = {n: [] for n in VARIANTS}
    for _ in range(args.repeats):
        for name, (runner, model) in runners.items():
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(runner(model.arrays, keys))
            walls[name].append(time.perf_counter() - t0)
            cpus[name].append(time.process_time() - c0)
    n_steps = next(iter(runners.values()))[1].n_steps
    print(f"machine: {platform.machine()} {os.cpu_count()} CPUs, {platform.platform()}")
    print(f"JAX {jax.__version__} {jax.default_backend()}, float32, {args.runs} runs x "
          f"{n_steps} steps, EKF, gnss_canyon with reflections, loose")  # fmt: skip
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    t_ref = statistics.median(walls["no defence"])
    c_ref = statistics.median(cpus["no defence"])
    for name in VARIANTS:
        t, c = statistics.median(walls[name]), statistics.median(cpus[name])
        rate = args.runs * n_steps / t
        print(f"{name:22s} first call {first_s[name]:6.1f} s   warm {t:6.3f} s "
              f"({rate:8.0f} run-steps/s, x{t / t_ref:4.2f})   CPU {c:6.2f} s "
              f"(x{c / c_ref:4.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
