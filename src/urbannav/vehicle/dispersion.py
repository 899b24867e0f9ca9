"""Aircraft dispersions (issue 32, item 4): each run's TRUE aircraft drawn about the nominal one.

The paper's truth and filter fly the same equations with the same parameters (Sec. III.C), so
its filters never meet a model error. With ``[vehicle.dispersion]`` the truth of run ``i``
flies

* ``p_i = p (1 + s_p e_p)`` for every :class:`~urbannav.vehicle.params.AircraftParams` field
  ``p`` with a relative 1-sigma ``s_p`` (mass, inertia, geometry, air density, aerodynamic
  coefficients), ``e_p ~ N(0, 1)`` clipped to +-3 (so ``s_p < 1/3`` keeps every sign);
* a thrust factor ``1 + s_T e_T`` (clipped likewise) on the commanded thrust ``F_T``: the
  motor delivers a different thrust for the same command;
* ``x_0,i = x_0 + sd_x * e_x``, ``e_x ~ N(0, I_12)``: the initial state.

The controller and the model-based filters keep the nominal ``p`` (their model of the
aircraft), so the mismatch is the one a real aircraft has. One key per run (the run's
``DISPERSION_DOMAIN`` stream, :mod:`urbannav.sim.streams`) draws the three, split in that
order. Pure JAX; ``sd`` zero gives exactly the nominal values.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.states import N_STATES
from urbannav.vehicle.params import AircraftParams

#: draws beyond this many standard deviations are clipped (a parameter keeps its sign)
CLIP_SIGMA = 3.0


class Dispersion(NamedTuple):
    """The dispersion's 1-sigmas as arrays (an engine input, traced): ``relative
    (n_params,)`` in :class:`AircraftParams` field order (0 for a field not drawn), ``thrust
    ()`` relative, ``initial_state (12,)`` absolute (SI)."""

    relative: Any
    thrust: Any
    initial_state: Any


def dispersion_arrays(relative: dict, thrust: float, initial_state: dict, names, dtype):
    """:class:`Dispersion` of a scenario's ``[vehicle.dispersion]`` (set-up, NumPy): the
    relative sigmas by field name, the thrust's, the initial state's by state name ``names``
    (``STATE_NAMES``)."""
    rel = np.array([float(relative.get(f, 0.0)) for f in AircraftParams._fields])
    x0 = np.array([float(initial_state.get(n, 0.0)) for n in names])
    return Dispersion(
        jnp.asarray(rel, dtype), jnp.asarray(float(thrust), dtype), jnp.asarray(x0, dtype)
    )


def draw(params: AircraftParams, x0, disp: Dispersion, key):
    """``(params_true, x0_true, thrust_factor)`` of one run (module docstring); ``key``: the
    run's dispersion key. ``params`` a pytree of scalars (the engine's cast parameters)."""
    dtype = jnp.asarray(x0).dtype
    k_p, k_t, k_x = jax.random.split(key, 3)
    n = len(AircraftParams._fields)
    e_p = jnp.clip(jax.random.normal(k_p, (n,), dtype), -CLIP_SIGMA, CLIP_SIGMA)
    e_t = jnp.clip(jax.random.normal(k_t, (), dtype), -CLIP_SIGMA, CLIP_SIGMA)
    e_x = jax.random.normal(k_x, (N_STATES,), dtype)
    factors = 1.0 + disp.relative * e_p
    true = AircraftParams(*[p * factors[j] for j, p in enumerate(params)])
    return true, x0 + disp.initial_state * e_x, 1.0 + disp.thrust * e_t
