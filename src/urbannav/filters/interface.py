"""The estimator interface: what every filter (EKF, ENKF, UKF, ...) gives the engine.

An estimator is one module in ``urbannav.filters`` with

* ``Options``: a frozen pydantic model of its own ``[filter]`` keys (e.g. the ENKF's
  ``particles``); the scenario schema collects them from the registry;
* ``build(options=None, **overrides) -> Estimator``: an instance of its subclass of
  :class:`Estimator` (the one base class of this plugin point), configured by the options.

Every method is pure and jit/vmap-able over a pytree ``state`` of the estimator's choosing (the
instance holds only static configuration). The state always describes an augmented vector
``x = [x_c, x_s0, x_s1, ...]``: the current
block ``x_c (nx,)`` and ``n_slots`` clone slots for delayed measurements (stochastic cloning,
Sec. III.E; Roumeliotis & Burdick 2002). Slot ``s`` refers to rows ``nx (1 + s) : nx (2 + s)``.
A mean-and-covariance estimator subclasses :class:`urbannav.filters.gaussian.GaussianEstimator`
(state ``GaussianState(x, P, occupied)``, its init, clone, release and moments shared).

``init(key, x0 (nx,), P0 (nx, nx), n_slots) -> state``
    the prior ``N(x0, P0)`` (drawn as the paper does, Sec. III.E) and empty slots.
``predict(state, u (nu,), step_fn, Q, key, inputs=None) -> state``
    ``x_c <- f(x_c, u) + w``, ``w ~ N(0, Q)``, clones held; ``step_fn(x (nx,), u) -> (nx,)``;
    ``Q (nx, nx)`` or its diagonal ``(nx,)`` (both forms give the same result). An estimator
    with ``process_input`` (static, True: the strapdown INS) is propagated by a sensor's
    samples instead of the aircraft model: ``inputs`` is then a :class:`ProcessInput` (the
    sample that arrives at this step, its validity, the sampling period and the sensor's
    traced parameters); the others get ``None`` and never see that sensor.
``update(state, model, z (m,), sigma, valid (), slot, key, aux=None) -> (state, UpdateInfo)``
    fuse ``z = h(x_b) + v``, ``v ~ N(0, R)`` with ``R = diag(sigma^2)`` for ``sigma (m,)`` (every
    sensor of the engine) or ``R = sigma`` for an ``(m, m)`` array, where ``x_b`` is the current block
    (``slot=None``) or clone slot ``slot`` (int, static or traced); ``model`` a
    :class:`MeasModel`; masked by ``valid`` (state unchanged, NaN innovation and NIS when False).
``clone(state, slot) -> state``, ``release(state, slot) -> state``
    copy the current block into ``slot`` / marginalise ``slot``.
``occupied(state) -> (n_slots,) bool``: the slots that hold a live clone (default: the
    state's ``occupied`` field).
``mean_cov(state) -> (x (nx,), P (nx, nx))``, ``mean_std(state) -> (x (nx,), sd (nx,))``
    of the current block (``mean_std`` defaults to the square root of ``diag(P)``).

Optional: ``gain_check(state_before, model, sigma, slot, info) -> (err, norm)`` for Appendix B
(the ensemble's gain against the closed-form one); ``ensemble_step`` (static bool): the process
model is applied to many states at once, so the engine hands it the unrolled RK4 that XLA fuses
across members; ``members`` (static int): the ensemble size of an ensemble estimator, 0 for one
that carries a mean and covariance (``urbannav bench`` counts particle-steps with it).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import jax.numpy as jnp

from urbannav.measurement import MeasModel


class UpdateInfo(NamedTuple):
    """Per-update diagnostics: ``innovation (m,)``, scalar ``nis`` (``νᵀ S⁻¹ ν``), and the gain
    ``K (n, m)`` the update applied (or None); NaN when not valid."""

    innovation: jnp.ndarray
    nis: jnp.ndarray
    K: jnp.ndarray | None = None


class ProcessInput(NamedTuple):
    """The process input of one step for an estimator with ``process_input``: ``z (m,)`` the
    sample that arrives (an IMU: ``[f_b (3,), w_b (3,)]``), ``valid ()`` (False: no sample at
    this step, the estimator holds), ``period_s ()`` the sampling period (traced), ``params``
    the input sensor's filter-side traced options (an IMU: its error parameters)."""

    z: Any
    valid: Any
    period_s: Any
    params: Any


class Estimator(abc.ABC):
    """The one base class of an estimator (see the module docstring for the maths and shapes).

    Subclasses implement the abstract methods; ``occupied`` and ``mean_std`` have defaults, and
    ``gain_check`` is None unless the estimator can compare its gain with a closed-form one."""

    #: ``filter.kind`` of the estimator (the registry's key)
    kind: ClassVar[str] = ""
    #: static: the process model is applied to many states at once (sigma points, members), so
    #: the engine hands ``predict`` the unrolled RK4 that XLA fuses across them
    ensemble_step: ClassVar[bool] = False
    #: static: propagated by a sensor's samples (``predict``'s ``inputs``, :class:`ProcessInput`;
    #: the strapdown INS by its IMU) rather than by the aircraft model
    process_input: ClassVar[bool] = False
    #: ensemble size ``M`` of an ensemble estimator (a "particle-step" is one member's step);
    #: 0 for an estimator that carries a mean and a covariance (EKF, UKF)
    members: int = 0
    #: Appendix B hook ``gain_check(state_before, model, sigma, slot, info, aux=None) ->
    #: (err, norm)``: a method where the estimator has one
    gain_check: Callable[..., Any] | None = None

    #: names of the states the estimator reports beyond the paper's 12 (:meth:`aux_mean_std`;
    #: the INS's IMU biases), recorded as ``aux_estimate`` / ``aux_std``
    aux_state_names: ClassVar[tuple[str, ...]] = ()

    def aux_mean_std(self, state) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Mean and standard deviation ``(n_aux,)`` of :attr:`aux_state_names`."""
        raise NotImplementedError

    @abc.abstractmethod
    def init(self, key, x0, P0, n_slots: int = 0) -> Any:
        """The prior ``N(x0, P0)`` and ``n_slots`` empty clone slots."""

    @abc.abstractmethod
    def predict(self, state, u, step_fn: Callable, Q, key=None, inputs=None) -> Any:
        """Propagate the current block; clones held (``inputs``: a :class:`ProcessInput` for
        an estimator with ``process_input``, else None)."""

    @abc.abstractmethod
    def update(
        self, state, model: MeasModel, z, sigma, valid=True, slot=None, key=None, aux=None
    ) -> tuple[Any, UpdateInfo]:
        """Fuse one measurement on the current block (``slot=None``) or clone ``slot``."""

    @abc.abstractmethod
    def clone(self, state, slot) -> Any:
        """Copy the current block into clone slot ``slot``."""

    @abc.abstractmethod
    def release(self, state, slot) -> Any:
        """Marginalise clone slot ``slot``."""

    @abc.abstractmethod
    def mean_cov(self, state) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Mean ``(nx,)`` and covariance ``(nx, nx)`` of the current block."""

    def occupied(self, state) -> jnp.ndarray:
        """``(n_slots,)`` bool: the slots that hold a live clone."""
        return state.occupied

    def mean_std(self, state) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Mean and standard deviation ``(nx,)`` of the current block."""
        xm, P = self.mean_cov(state)
        return xm, jnp.sqrt(jnp.clip(jnp.diag(P), 0))
