"""Throughput of urbannav.city.classify.classify: 1e6 points on the presets (not a test).

Run: python benchmarks/city_classify.py [N] — prints points/s per preset (float32 and float64).
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.city import generate
from urbannav.city.classify import classify


def bench(city, n: int, dtype, chunk: int = 1 << 17) -> float:
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(0, 700, n), rng.uniform(-60, 60, n), rng.uniform(0, 120, n)], -1)
    pts = jnp.asarray(pts, dtype)

    @jax.jit
    def run(p):
        # lax.map over chunks keeps the (points x blocks x 4) working set bounded
        a, s = jax.lax.map(lambda q: classify(city, q), p.reshape(-1, chunk, 3))
        return a.reshape(-1), s.reshape(-1)

    jax.block_until_ready(run(pts))  # compile
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(run(pts))
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    n = int(float(sys.argv[1])) if len(sys.argv) > 1 else 1 << 20
    n += (-n) % (1 << 17)  # whole chunks
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {n} points")
    for name in ("high-canyon", "realistic"):
        city = generate.preset(name)
        for dtype in (jnp.float32,):
            r = bench(city, n, dtype)
            print(f"{name:12s} blocks={city.n_blocks:3d} {jnp.dtype(dtype).name}: {r:.3e} points/s")


if __name__ == "__main__":
    main()
