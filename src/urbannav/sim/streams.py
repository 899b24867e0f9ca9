"""The closed loop's random streams: which key draws what (issue 16, item 2).

Every random number of run ``i`` descends from its run key alone::

    run_key(i)       = fold_in(PRNGKey(seed), i)                    (sim.montecarlo.run_keys)
    init             = fold_in(run_key, INIT_DOMAIN)     the filter's initial draw (Table 8)
    filter           = fold_in(run_key, FILTER_DOMAIN)   process noise, perturbed observations
    truth            = fold_in(run_key, TRUTH_DOMAIN)    the truth's process noise (if any)
    air              = fold_in(run_key, AIR_DOMAIN)      Dryden turbulence (urbannav.wind.field)
    dispersion       = fold_in(run_key, DISPERSION_DOMAIN)  the true aircraft's draws, once per
                                                         run (urbannav.vehicle.dispersion)
    sensor(name)     = fold_in(fold_in(run_key, SENSOR_DOMAIN), name_hash(name))
                                                         (urbannav.sensors.noise)
    step key         = fold_in(stream, k)                k = the integer clock
    filter step keys = split(fold_in(filter, k), 1 + n_sensors)
                       [0]: predict (ENKF: N(0, Q) per member), [1 + j(s)]: sensor s's
                       analysis (ENKF: the perturbed observations of Eqs. B1-B2), where j(s)
                       is the sensor's rank among the sensors that can ever deliver a
                       measurement, in suite order (analysis_key_index)

The generator is JAX's Threefry-2x32 (20 rounds, Salmon et al. 2011) throughout; the ENKF's
member draws take its words directly (``filters.threefry.standard_normal``: both halves of every
block, ``sqrt(2) erfinv(u)``). Because each stream is a pure function of ``(seed, i, domain,
name, k)``, run ``i`` is bit-identical on any chunking or executor, and a sensor's
measurement noise depends on its own name only. The ENKF's analysis keys go by rank among the
sensors that can deliver: a never-available sensor takes a key behind all the others, so adding
one changes no other draw (with the partitionable Threefry split, ``split(key, n)[j]`` does not
depend on ``n``); adding a sensor that delivers shifts the analysis keys of the sensors after it
in suite order. The statistical tests of these streams, composed as the
engine composes them, are in ``tests/sim/test_random_streams.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import numpy as np

from urbannav.wind.field import AIR_DOMAIN

#: Domains that separate the run key's streams (sensors use their own, see sensors.noise).
FILTER_DOMAIN = 0x5EED_F11
INIT_DOMAIN = 0x5EED_1A1
TRUTH_DOMAIN = 0x5EED_7A7
DISPERSION_DOMAIN = 0x5EED_D15


class RunStreams(NamedTuple):
    """The keys of one run's streams (each a threefry key, shape ``(2,)`` uint32)."""

    init: jax.Array
    filter: jax.Array
    truth: jax.Array
    air: jax.Array


def run_streams(run_key: jax.Array) -> RunStreams:
    """Split the run key into its streams by domain (jit/vmap-safe)."""
    return RunStreams(
        init=jax.random.fold_in(run_key, INIT_DOMAIN),
        filter=jax.random.fold_in(run_key, FILTER_DOMAIN),
        truth=jax.random.fold_in(run_key, TRUTH_DOMAIN),
        air=jax.random.fold_in(run_key, AIR_DOMAIN),
    )


def analysis_key_index(never: Sequence[bool]) -> np.ndarray:
    """``(n_sensors,)`` int32: the analysis key index ``j(s)`` of each sensor of a suite (in
    suite order), given which sensors are never available (availability ``"none"`` in every
    class). The sensors that can deliver take ``0, 1, ...`` in suite order, the never-available
    ones the indices after them. So a point with a sensor added that never delivers (a study's
    shared suite, :func:`urbannav.sweeps.share.share_suites`) draws exactly what the point
    without it draws."""
    never = [bool(n) for n in never]
    live = [i for i, n in enumerate(never) if not n]
    dead = [i for i, n in enumerate(never) if n]
    out = np.zeros(len(never), np.int32)
    for j, i in enumerate(live + dead):
        out[i] = j
    return out


def step_key(stream: jax.Array, k) -> jax.Array:
    """The key of ``stream`` at step ``k`` (int, may be traced)."""
    return jax.random.fold_in(stream, k)
