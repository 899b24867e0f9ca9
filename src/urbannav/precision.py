"""The closed loop's floating-point precision (``[montecarlo] precision``) and JAX's 64-bit mode.

JAX computes in float32 unless its 64-bit mode (``jax_enable_x64``) is on; with it off, an array
asked for as float64 silently comes back as float32. A scenario with ``precision = "float64"``
therefore needs the mode on while its model is built (the arrays are cast then) and while it
runs. The rules, used by ``urbannav run``, ``sweep`` and ``reproduce``:

- :func:`x64_scope` turns the mode on, in the calling thread only, for a float64 study; it never
  turns it off, and a float32 study runs exactly as before (float32 results do not depend on the
  mode: the engine casts every array to the model's dtype).
- :func:`enable_globally` turns it on for the whole process (every thread), for commands whose
  studies run in worker threads (``urbannav reproduce``).
- :func:`check_model` refuses (:class:`InputError`, exit 2) a model that would compute in
  another precision than it reports: float64 asked for but its arrays are float32 (built while
  the mode was off), or the mode off when it is to run.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from typing import Any

import jax
import numpy as np

from urbannav.errors import InputError

FLOAT64 = np.dtype(np.float64)
FLOAT32 = np.dtype(np.float32)


def scenario_dtype(scenario: Any) -> np.dtype:
    """The dtype a scenario's ``[montecarlo] precision`` asks for."""
    return FLOAT64 if scenario.montecarlo.precision == "float64" else FLOAT32


def needs_x64(scenario_or_dtype: Any) -> bool:
    """Whether a scenario (or a dtype) needs JAX's 64-bit mode."""
    if hasattr(scenario_or_dtype, "montecarlo"):
        return scenario_dtype(scenario_or_dtype) == FLOAT64
    return np.dtype(scenario_or_dtype) == FLOAT64


def x64_enabled() -> bool:
    """Whether JAX's 64-bit mode is on in this thread."""
    return bool(jax.config.jax_enable_x64)


@contextlib.contextmanager
def x64_scope(on: bool) -> Iterator[None]:
    """Within the block, this thread runs with the 64-bit mode on if ``on`` (else unchanged)."""
    if on and not x64_enabled():
        with jax.enable_x64(True):
            yield
    else:
        yield


@contextlib.contextmanager
def exact_x64(value: bool) -> Iterator[None]:
    """Within the block, this thread's 64-bit mode is exactly ``value`` (sweep tasks: a worker
    computes in the mode its submitter asked for)."""
    if x64_enabled() == bool(value):
        yield
    else:
        with jax.enable_x64(bool(value)):
            yield


def enable_globally(scenarios: Iterable[Any]) -> bool:
    """Turn the 64-bit mode on for the whole process if any scenario asks for float64; returns
    whether it is on afterwards."""
    if any(needs_x64(s) for s in scenarios) and not x64_enabled():
        jax.config.update("jax_enable_x64", True)
    return x64_enabled()


def check_model(model: Any) -> None:
    """Refuse a model that would not compute in the precision it reports (see module doc)."""
    want = np.dtype(model.dtype)
    got = np.dtype(np.asarray(model.arrays.x0).dtype)
    if got != want:
        raise InputError(
            f"the model asks for {want.name} but its arrays are {got.name}: it was built while "
            "JAX's 64-bit mode was off; build it inside urbannav.precision.x64_scope(True)",
            field="montecarlo.precision",
            value=want.name,
        )
    if want == FLOAT64 and not x64_enabled():
        raise InputError(
            "float64 needs JAX's 64-bit mode, which is off in this thread "
            "(run inside urbannav.precision.x64_scope(True) or set JAX_ENABLE_X64=1)",
            field="montecarlo.precision",
            value=want.name,
        )


def check_record(rec: dict[str, np.ndarray], model: Any) -> None:
    """Refuse results whose floating-point arrays are not of the model's dtype."""
    want = np.dtype(model.dtype)
    for name in ("truth", "estimate", "std", "nees"):
        if name in rec and np.dtype(rec[name].dtype) != want:
            raise InputError(
                f"the closed loop computed {name} in {np.dtype(rec[name].dtype).name}, "
                f"not the {want.name} the scenario asks for",
                field="montecarlo.precision",
                value=want.name,
            )
