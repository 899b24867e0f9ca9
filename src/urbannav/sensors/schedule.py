"""Sensor schedules on the integer clock ``k`` (``t = k * dt_s``).

A sensor acquires (samples the TRUE state) at steps

    k_acq = phase_steps + n * period_steps,   n = 0, 1, 2, ...

and its measurement arrives at the filter ``delay_steps`` later, ``k_arr = k_acq + delay_steps``
(Table 4's "sampling delay"). ``Schedule`` holds Python ints (static, hashable); the
predicates ``is_acquisition`` / ``is_arrival`` accept a Python or traced integer ``k`` and return
a boolean (array) without Python branching, so they can be used inside ``jit``/``scan``.

Conversion from seconds (``from_seconds``) rejects a period, phase or delay that is not a whole
number of steps within a relative tolerance ``STEP_REL_TOL`` (0.1 %: any rate printed to three
significant figures, e.g. Table 4's 6.67 Hz = 1/0.15 s, maps onto its intended step count),
unless rounding is asked for.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from urbannav.errors import InputError

#: Relative tolerance for "a whole number of steps" (see module docstring).
STEP_REL_TOL = 1e-3
#: Absolute tolerance in steps (floating-point noise of values like 0.15 / 0.01).
STEP_ABS_TOL = 1e-9


class Schedule(NamedTuple):
    """Schedule in steps of ``dt_s``: ``period_steps >= 1``, ``phase_steps >= 0``,
    ``delay_steps >= 0``. Python ints at set-up; inside the engine the same fields may be
    traced int32 scalars (:func:`traced`), so that a trade study over rates, phases and delays
    runs one compiled program (the predicates below take either)."""

    period_steps: int
    phase_steps: int
    delay_steps: int


class Capacity(NamedTuple):
    """Static storage of one sensor's measurements in flight: ``ring`` delay-line entries
    (``>= floor(d / T) + 1``) and ``slots`` clone slots of a delayed filter
    (``>= ceil(d / T)``; 0: the sensor is fused at its arrival with no clone). Larger values
    than a schedule needs are exact (the round robin just uses more entries); a study pads its
    points to the largest (:func:`pad_capacity`), so they share one compiled program."""

    ring: int
    slots: int


def capacity(schedule: Schedule, *, clone: bool = True) -> Capacity:
    """The smallest :class:`Capacity` of a (static) schedule; ``clone=False``: no clone slots
    (the "acquisition" and "naive" fusion modes)."""
    return Capacity(
        schedule.delay_steps // schedule.period_steps + 1,
        max_in_flight(schedule) if clone else 0,
    )


def pad_capacity(caps) -> Capacity:
    """The elementwise largest of several capacities of one sensor. (A point where the
    sensor is undelayed keeps ``slots = 0``, see :func:`urbannav.sim.setup.build_model`: its
    fusion is not routed through a clone, so a study over delays that include 0 has two
    structures.)"""
    caps = list(caps)
    return Capacity(max(c.ring for c in caps), max(c.slots for c in caps))


def as_array(schedules) -> np.ndarray:
    """``(n, 3)`` int32 rows ``(period, phase, delay)`` of static schedules (engine input)."""
    rows = [tuple(int(v) for v in s) for s in schedules]
    return np.asarray(rows, dtype=np.int32).reshape(len(rows), 3)


def traced(row) -> Schedule:
    """A :class:`Schedule` of (traced) int32 scalars from one row of :func:`as_array`."""
    return Schedule(row[0], row[1], row[2])


def _whole_steps(value_s: float, dt_s: float, *, field: str, round_to_steps: bool) -> int:
    steps = value_s / dt_s
    n = round(steps)
    if not round_to_steps and abs(steps - n) > STEP_REL_TOL * abs(steps) + STEP_ABS_TOL:
        raise InputError(
            f"{value_s:g} s is {steps:.6g} time steps of dt = {dt_s:g} s, not a whole number "
            f"(tolerance {STEP_REL_TOL:g} relative); change it or set round_to_steps = true",
            field=field,
            value=value_s,
        )
    return int(n)


def _finite_number(value: float, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=field, value=value) from None
    if not math.isfinite(v):
        raise InputError("must be a finite number", field=field, value=value)
    return v


def from_seconds(
    *,
    rate_hz: float,
    delay_s: float,
    dt_s: float,
    phase_s: float = 0.0,
    round_to_steps: bool = False,
    field_prefix: str = "sensor",
) -> Schedule:
    """Build a ``Schedule`` from a rate, delay and phase in seconds.

    period_steps = (1 / rate_hz) / dt_s, delay_steps = delay_s / dt_s, phase_steps =
    phase_s / dt_s, each a whole number within ``STEP_REL_TOL`` (or rounded when
    ``round_to_steps``; a rounded period is at least one step). Errors name
    ``{field_prefix}.rate_hz`` / ``.delay_s`` / ``.phase_s``.
    """
    dt = _finite_number(dt_s, "dt_s")
    if dt <= 0:
        raise InputError("time step must be positive", field="dt_s", value=dt_s)
    rate = _finite_number(rate_hz, f"{field_prefix}.rate_hz")
    if rate <= 0:
        raise InputError("rate must be positive", field=f"{field_prefix}.rate_hz", value=rate_hz)
    delay = _finite_number(delay_s, f"{field_prefix}.delay_s")
    if delay < 0:
        raise InputError(
            "delay must not be negative", field=f"{field_prefix}.delay_s", value=delay_s
        )
    phase = _finite_number(phase_s, f"{field_prefix}.phase_s")
    if phase < 0:
        raise InputError(
            "phase must not be negative", field=f"{field_prefix}.phase_s", value=phase_s
        )
    faster = f"rate is faster than the time step (1/dt = {1.0 / dt:g} Hz)"
    if rate * dt > 1.0 + STEP_REL_TOL and not round_to_steps:  # before the whole-step test
        raise InputError(
            f"{faster}: set a smaller montecarlo.dt_s", field=f"{field_prefix}.rate_hz",
            value=rate_hz,
        )  # fmt: skip
    period = _whole_steps(
        1.0 / rate, dt, field=f"{field_prefix}.rate_hz", round_to_steps=round_to_steps
    )
    if period < 1:
        if not round_to_steps:
            raise InputError(
                faster,
                field=f"{field_prefix}.rate_hz",
                value=rate_hz,
            )
        period = 1
    delay_steps = _whole_steps(
        delay, dt, field=f"{field_prefix}.delay_s", round_to_steps=round_to_steps
    )
    phase_steps = _whole_steps(
        phase, dt, field=f"{field_prefix}.phase_s", round_to_steps=round_to_steps
    )
    return Schedule(period, phase_steps, delay_steps)


def is_acquisition(schedule: Schedule, k):
    """True where step ``k`` (int or int array, may be traced) is an acquisition step:
    ``k >= phase`` and ``(k - phase) mod period == 0``."""
    k = jnp.asarray(k)
    d = k - schedule.phase_steps
    return (d >= 0) & (jnp.mod(d, schedule.period_steps) == 0)


def is_arrival(schedule: Schedule, k):
    """True where a measurement arrives at step ``k``: ``k - delay`` is an acquisition step."""
    return is_acquisition(schedule, jnp.asarray(k) - schedule.delay_steps)


def acquisition_step_of_arrival(schedule: Schedule, k):
    """The acquisition step of a measurement arriving at ``k`` (``k - delay``)."""
    return jnp.asarray(k) - schedule.delay_steps


def acquisition_steps(schedule: Schedule, n_steps: int) -> np.ndarray:
    """All acquisition steps in ``[0, n_steps)`` (int64 array, ascending)."""
    return np.arange(schedule.phase_steps, max(n_steps, 0), schedule.period_steps, dtype=np.int64)


def arrival_steps(schedule: Schedule, n_steps: int) -> np.ndarray:
    """All arrival steps in ``[0, n_steps)`` (int64 array, ascending)."""
    start = schedule.phase_steps + schedule.delay_steps
    return np.arange(start, max(n_steps, 0), schedule.period_steps, dtype=np.int64)


def max_in_flight(schedule: Schedule) -> int:
    """Most measurements acquired but not yet arrived at any one step (after a step's arrival
    is fused and its acquisition taken): ``ceil(delay / period)`` — the clone slots a delayed
    filter needs for this sensor (0 for an undelayed one).

    Acquisitions ``j`` and ``j + c`` share a slot (round robin, :func:`slot_of`); they never
    overlap when ``c T >= d``, so ``c = ceil(d / T)`` is the smallest sufficient count."""
    if schedule.delay_steps <= 0:
        return 0
    return -(-schedule.delay_steps // schedule.period_steps)


def slot_of(schedule: Schedule, k_acq, n_slots: int):
    """Round-robin slot ``((k_a - phase) div period) mod n_slots`` of the acquisition at step
    ``k_a`` (int or traced): the clone slot of a delayed filter, and the place of the
    measurement in the engine's delay line. The Python int ``0`` when ``n_slots == 1``."""
    if n_slots == 1:
        return 0
    j = jnp.floor_divide(jnp.asarray(k_acq) - schedule.phase_steps, schedule.period_steps)
    return jnp.remainder(j, n_slots).astype(jnp.int32)


def without_delay(schedule: Schedule) -> Schedule:
    """The same schedule with ``delay_steps = 0``: the paper's "no delay" runs (Tables 9-10),
    where every measurement is fused at its acquisition. The one place delays are zeroed."""
    return schedule._replace(delay_steps=0)
