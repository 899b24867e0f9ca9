"""The estimator interface: what every filter (EKF, ENKF, UKF, ...) gives the engine.

An estimator is one module in ``urbannav.filters`` with

* ``Options``: a frozen pydantic model of its own ``[filter]`` keys (e.g. the ENKF's
  ``particles``); the scenario schema collects them from the registry;
* ``build(options=None, **overrides) -> Estimator``: the pure functions below, closed over the
  options.

Every function is pure and jit/vmap-able over a pytree ``state`` of the estimator's choosing.
The state always describes an augmented vector ``x = [x_c, x_s0, x_s1, ...]``: the current
block ``x_c (nx,)`` and ``n_slots`` clone slots for delayed measurements (stochastic cloning,
Sec. III.E; Roumeliotis & Burdick 2002). Slot ``s`` refers to rows ``nx (1 + s) : nx (2 + s)``.

``init(key, x0 (nx,), P0 (nx, nx), n_slots) -> state``
    the prior ``N(x0, P0)`` (drawn as the paper does, Sec. III.E) and empty slots.
``predict(state, u (nu,), step_fn, Q, key) -> state``
    ``x_c <- f(x_c, u) + w``, ``w ~ N(0, Q)``, clones held; ``step_fn(x (nx,), u) -> (nx,)``;
    ``Q (nx, nx)`` (or its diagonal ``(nx,)``).
``update(state, model, z (m,), sigma (m,), valid (), slot, key, aux=None) -> (state, UpdateInfo)``
    fuse ``z = h(x_b) + v``, ``v ~ N(0, diag(sigma^2))`` where ``x_b`` is the current block
    (``slot=None``) or clone slot ``slot`` (int, static or traced); ``model`` a
    :class:`MeasModel`; masked by ``valid`` (state unchanged, NaN innovation and NIS when False).
``clone(state, slot) -> state``, ``release(state, slot) -> state``
    copy the current block into ``slot`` / marginalise ``slot``.
``occupied(state) -> (n_slots,) bool``: the slots that hold a live clone.
``mean_cov(state) -> (x (nx,), P (nx, nx))``, ``mean_std(state) -> (x (nx,), sd (nx,))``
    of the current block.

Optional: ``gain_check(state_before, model, sigma, slot, info) -> (err, norm)`` for Appendix B
(the ensemble's gain against the closed-form one); ``ensemble_step`` (static bool): the process
model is applied to many states at once, so the engine hands it the unrolled RK4 that XLA fuses
across members; ``members`` (static int): the ensemble size of an ensemble estimator, 0 for one
that carries a mean and covariance (``urbannav bench`` counts particle-steps with it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class MeasModel(NamedTuple):
    """How a measurement relates to one ``nx`` block of the state (Eq. 4 and beyond).

    ``idx``: static tuple of measured state indices, ``z = x[idx] + v`` (the linear selection
    ``H`` of Eq. 4, the fast path every estimator special-cases); or ``h``: a pure function
    ``h(x (nx,), aux) -> (m,)`` (nonlinear; ``aux`` is a pytree the sensor stored with the
    measurement at acquisition, e.g. beacon or satellite positions). Exactly one of the two.
    """

    idx: tuple[int, ...] | None = None
    h: Callable | None = None

    @property
    def linear(self) -> bool:
        return self.h is None

    def predict(self, x, aux=None):
        """``h(x)`` of one block ``x (nx,)``: ``(m,)``."""
        if self.h is None:
            return x[jnp.asarray(self.idx)]
        return self.h(x, aux)

    def jacobian(self, x, aux=None):
        """``(h(x) (m,), H = dh/dx (m, nx))``; the selection matrix on the linear path."""
        if self.h is None:
            nx = x.shape[0]
            H = jnp.eye(nx, dtype=x.dtype)[jnp.asarray(self.idx)]
            return x[jnp.asarray(self.idx)], H

        def f(xx):
            y = self.h(xx, aux)
            return y, y

        H, y = jax.jacfwd(f, has_aux=True)(x)
        return y, H


def as_model(model_or_idx) -> MeasModel:
    """A :class:`MeasModel` from a model, a tuple of indices or a callable ``h(x, aux)``."""
    if isinstance(model_or_idx, MeasModel):
        return model_or_idx
    if callable(model_or_idx):
        return MeasModel(h=model_or_idx)
    return MeasModel(idx=tuple(int(i) for i in model_or_idx))


class UpdateInfo(NamedTuple):
    """Per-update diagnostics: ``innovation (m,)``, scalar ``nis`` (``νᵀ S⁻¹ ν``), and the gain
    ``K (n, m)`` the update applied (or None); NaN when not valid."""

    innovation: jnp.ndarray
    nis: jnp.ndarray
    K: jnp.ndarray | None = None


class Estimator(NamedTuple):
    """The functions of one estimator, closed over its options (see the module docstring)."""

    kind: str
    init: Callable[..., Any]
    predict: Callable[..., Any]
    update: Callable[..., Any]
    clone: Callable[..., Any]
    release: Callable[..., Any]
    occupied: Callable[..., Any]
    mean_cov: Callable[..., Any]
    mean_std: Callable[..., Any]
    gain_check: Callable[..., Any] | None = None
    ensemble_step: bool = False
    #: ensemble size ``M`` of an ensemble estimator (a "particle-step" is one member's step);
    #: 0 for an estimator that carries a mean and a covariance (EKF, UKF)
    members: int = 0
