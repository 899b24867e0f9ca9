"""RK4 throughput of the vehicle model on a (12, M) ensemble (struct of arrays), float32.

Prints member-steps/s for a jitted lax.scan of RK4 steps; no assertions.
Usage: python benchmarks/vehicle_rk4.py [M] [steps]
"""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.vehicle import dynamics, integrate, params, trim


def main() -> None:
    m = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    ac = params.aircraft()
    tr = trim.trim(ac, 30.0, 0.0, 50.0)
    f = jax.vmap(dynamics.derivatives, in_axes=(1, None, None), out_axes=1)
    rng = np.random.default_rng(0)
    x0 = jnp.asarray(tr.x[:, None] + 0.01 * rng.standard_normal((12, m)), jnp.float32)
    u = jnp.asarray(tr.u, jnp.float32)

    @jax.jit
    def run(x):
        def body(x, _):
            return integrate.rk4_step(f, x, u, 0.01, ac), None

        return jax.lax.scan(body, x, None, length=steps)[0]

    run(x0).block_until_ready()
    t0 = time.perf_counter()
    out = run(x0).block_until_ready()
    dt = time.perf_counter() - t0
    assert bool(jnp.all(jnp.isfinite(out)))
    print(f"M={m} steps={steps} float32: {m * steps / dt:.3e} member-steps/s ({dt:.3f} s)")


if __name__ == "__main__":
    main()
