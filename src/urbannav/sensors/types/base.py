"""The one base class of a sensor measurement model (the plugin point of :mod:`.types`).

A model is a subclass of :class:`SensorModel` in one module of ``urbannav.sensors.types`` and
one line of :data:`urbannav.sensors.types.MODELS`; a catalogue type names it with ``model =
"..."``. The engine calls only these methods (the instance ``inst`` is a static, hashable
:class:`~urbannav.sensors.suite.SensorInstance` whose ``extra`` holds the model's own static
parameters; ``p`` a :class:`~urbannav.sensors.noise_params.NoiseParams` of arrays, possibly
traced). Every method is pure; the run-time ones are jit/vmap-able.

Required: ``configure`` and ``meas_model`` (and ``SCHEMA``/``FIELDS`` when the model has
scenario keys of its own). Optional hooks have the defaults of the paper's Eq. 4 sensors: the
sigma and availability of the instance's class table (Tables 4-6, :meth:`SensorModel.sigma_valid`),
no city, the standard acquisition ``z = h(x_true) + sigma N(0, I)``, no traced options, no
diagnostics, air-relative speeds.
"""

from __future__ import annotations

import abc
import math
from typing import Any, ClassVar

import jax.numpy as jnp

from urbannav.errors import InputError
from urbannav.measurement import MeasModel


def positive_sigma(value: Any, field_: str, what: str, unit: str) -> float:
    """``value`` as a float sigma of a model's own noise key, or :class:`InputError` naming
    ``field_``: "``what`` must be a number (``unit``)" for a non-number (a bool included),
    "... must be finite and positive" for NaN, an infinity or ``<= 0``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{what} must be a number ({unit})", field=field_, value=value)
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise InputError(f"{what} must be finite and positive", field=field_, value=v)
    return v


def class_index(env):
    """``(ALT - 1, SL - 1)`` of ``env`` (:class:`~urbannav.sensors.acquisition.Env`, Figs.
    8-9) clipped to the ``(3, 3)`` tables: the row and column of Tables 2 and 4-6."""
    a = jnp.clip(jnp.asarray(env.alt_class, jnp.int32), 1, 3) - 1
    s = jnp.clip(jnp.asarray(env.sl_class, jnp.int32), 1, 3) - 1
    return a, s


def class_table(env, p):
    """``(sigma (m,), valid ())`` of the class table: ``p.sigma_table[:, a, s]`` and
    ``p.available[a, s]`` at ``(a, s) = class_index(env)`` (Tables 4-6; ``p`` a
    :class:`~urbannav.sensors.noise_params.NoiseParams`)."""
    a, s = class_index(env)
    return p.sigma_table[:, a, s], p.available[a, s]


class SensorModel(abc.ABC):
    """A sensor measurement model: ``z = h(x) + v`` with the sigma and availability it states.

    Class attributes: ``SCHEMA``, the ``[sensors.NAME]`` keys only this model takes, ``name ->
    (annotation, pydantic Field)`` (the scenario schema collects them; other models refuse
    them); ``FIELDS`` their names (a model may also accept a key declared by another, e.g.
    LTE OTDOA's ``nlos``); ``needs_city``: :meth:`resolve` binds data from the city (the
    engine builds it before resolving the suite)."""

    SCHEMA: ClassVar[dict[str, tuple[Any, Any]]] = {}
    FIELDS: ClassVar[tuple[str, ...]] = ()
    needs_city: ClassVar[bool] = False
    #: the acquisition reads the truth's specific force (``Env.specific_force_b``, which the
    #: engine then computes from the truth's motion: an IMU)
    senses_specific_force: ClassVar[bool] = False
    #: the samples are a process input (an estimator that is propagated by them, the INS,
    #: takes them in ``predict``; the others do not fuse them): an IMU
    process_input: ClassVar[bool] = False

    # ---- required ------------------------------------------------------------------------

    @abc.abstractmethod
    def configure(self, cfg, d, rate_hz: float, prefix: str):
        """Set-up (NumPy): ``cfg`` a :class:`~urbannav.sensors.suite.SensorConfig`, ``d`` the
        catalogue defaults of its type, ``prefix`` the field path for errors ->
        :class:`~urbannav.sensors.types.Resolved` (measured states and indices, true and filter
        1-sigma tables ``(m, 3, 3)`` by [ALT-1, SL-1], the model's static ``extra``)."""

    @abc.abstractmethod
    def meas_model(self, inst) -> MeasModel:
        """The measurement function: a linear selection ``idx`` or a nonlinear ``h(x, aux)``."""

    # ---- optional hooks (defaults: an Eq. 4 sensor) --------------------------------------

    def sigma_valid(self, inst, env, p, dtype):
        """``(sigma (m,), valid ())``: the 1-sigma and the availability at the true position
        (``env``: :class:`~urbannav.sensors.acquisition.Env`) under the parameters ``p``.
        Default: the class's column of the ``(m, 3, 3)`` table, ``sigma = p.sigma_table[:, a,
        s]``, ``valid = p.available[a, s]`` with ``(a, s) = (ALT - 1, SL - 1)`` (Tables 4-6)."""
        return class_table(env, p)

    def check(self, section) -> tuple[str, str] | None:
        """Schema-level rule on the scenario section: ``(key, message)`` of a violation, or
        ``None``."""
        return None

    def resolve(self, inst, city, site=None):
        """The instance with what it needs from the city bound (``site``: where and when,
        :class:`urbannav.gnss.site.Site`); identity by default."""
        return inst

    def has_own_acquisition(self, inst) -> bool:
        """Static: ``inst`` acquires through :meth:`measure` (which may read its static tables)
        rather than Eq. 4 with the traced :class:`NoiseParams`."""
        return False

    def uses_prior(self, inst) -> bool:
        """Static: the acquisition is aided by the navigation filter's latest estimate (a
        receiver that predicts from its prior position which signals are blocked, e.g. GNSS's
        3D-mapping-aided NLOS handling); :meth:`measure` is then given ``prior``."""
        return False

    def measure(self, inst, x_true, env, key, k, dtype, params, filter_params, prior=None):
        """The model's own acquisition at step ``k``: ``(z (m,), filter_sigma (m,), valid (),
        aux)`` (``aux``: a pytree stored with the measurement and given to ``h(x, aux)``;
        ``params.available`` must be honoured), or ``None`` for the standard path. Called
        where :meth:`has_own_acquisition` is true. ``prior``: with :meth:`uses_prior`, the
        filter's latest ``(mean (nx,), cov (nx, nx))`` (the previous step's estimate)."""
        return None

    def measure_diagnostics(
        self, inst, x_true, env, key, k, dtype, params, filter_params, prior=None
    ):
        """:meth:`measure` and :meth:`diagnostics` from one evaluation: ``((z, filter_sigma,
        valid, aux), diagnostics tuple)``, or ``None`` to compute them separately."""
        return None

    # ---- error processes with memory (a drifting bias: the state lives in the engine's carry)

    def init_state(self, inst, key, dtype, params) -> Any:
        """Static choice and per-run draw: the error process's state at the start of a run (a
        pytree of arrays of ``dtype``, e.g. a turn-on bias and a Gauss-Markov bias), or
        ``None`` for a sensor whose errors are white (every paper sensor). ``key``: the run's
        key of this sensor's state (:func:`urbannav.sensors.noise.state_key`)."""
        return None

    def advance_state(self, inst, state, key, period_s, dtype, params) -> Any:
        """The state at this acquisition from the one at the previous acquisition,
        ``period_s`` (traced) earlier; ``key``: this acquisition's key of the state."""
        return state

    def acquire_with_state(
        self, inst, x_true, env, key, state_key, period_s, dtype, state, params, filter_params
    ):
        """The model's own acquisition with its error state: ``((z, filter_sigma, valid,
        aux), state)`` at this acquisition, the state advanced for the next (``state_key``:
        this acquisition's key of the state stream; ``period_s``: the sampling period), or
        ``None`` for the standard path (:meth:`advance_state`, then Eq. 4 plus
        :meth:`state_error`)."""
        return None

    def truth_names(self, inst) -> tuple[str, ...]:
        """Names of the error process's values recorded beside the estimates (an IMU's
        biases, which an INS estimates); ``()`` by default."""
        return ()

    def truth_values(self, inst, state):
        """``(n,)`` the values of :meth:`truth_names` of ``state``."""
        raise NotImplementedError

    def state_error(self, inst, state, x_true, env, dtype, params):
        """``(m,)``: what the state adds to ``h(x_true)`` (before the white noise)."""
        raise NotImplementedError

    def traced_options(self, inst, dtype, filter: bool = False) -> Any:
        """The model's settings read as traced engine inputs (``NoiseParams.options``, a
        pytree of arrays of ``dtype``; the filter's when ``filter``); ``()`` by default."""
        return ()

    def structure(self, inst):
        """The instance with its traced settings taken out (what a compiled program depends
        on, :mod:`urbannav.sim.runners`); identity by default."""
        return inst

    def diagnostic_names(self, inst) -> tuple[str, ...]:
        """Names of the values recorded per step (``<sensor>_<name>`` in results)."""
        return ()

    def diagnostics(self, inst, x_true, env, k, dtype, params) -> tuple:
        """Values of :meth:`diagnostic_names` at the true state at step ``k``."""
        return ()

    def ground_relative(self, inst) -> tuple[bool, ...]:
        """Per measured component: a ground-relative speed (measured as ``|v_g|`` in wind,
        :mod:`urbannav.wind.ground`)? All false by default."""
        return (False,) * len(inst.idx)
