"""The estimator registry: ``filter.kind`` -> the module that implements it.

Each module provides ``Options`` (its own ``[filter]`` keys, a frozen pydantic model) and
``build(options=None, **overrides) -> Estimator`` (see :mod:`urbannav.filters.interface`).
Adding an estimator is its module plus one line here; nothing outside ``urbannav.filters``
asks which estimator it has.
"""

from __future__ import annotations

import importlib
import inspect
from types import ModuleType
from typing import Any

from pydantic import BaseModel, ValidationError

from urbannav.errors import InputError
from urbannav.filters.interface import Estimator

#: kind -> module under urbannav.filters (one line per estimator)
ESTIMATORS: dict[str, str] = {
    "ekf": "urbannav.filters.ekf",
    "enkf": "urbannav.filters.enkf",
    "ukf": "urbannav.filters.ukf",
    "ins": "urbannav.filters.ins",
}


def kinds() -> tuple[str, ...]:
    """The registered ``filter.kind`` values."""
    return tuple(ESTIMATORS)


def module(kind: str) -> ModuleType:
    """The module of estimator ``kind`` (InputError naming ``kind`` for an unknown one)."""
    if kind not in ESTIMATORS:
        raise InputError(
            f"unknown filter kind; known: {', '.join(ESTIMATORS)}", field="kind", value=kind
        )
    return importlib.import_module(ESTIMATORS[kind])


def options_model(kind: str) -> type[BaseModel]:
    """The ``Options`` class of ``kind``."""
    return module(kind).Options


def option_fields() -> dict[str, tuple[str, Any]]:
    """Every estimator's option: ``name -> (kind, pydantic FieldInfo)``; names are unique."""
    out: dict[str, tuple[str, Any]] = {}
    for kind in ESTIMATORS:
        for name, info in options_model(kind).model_fields.items():
            if name in out:
                raise RuntimeError(f"filter option {name!r} of {kind} is also {out[name][0]}'s")
            out[name] = (kind, info)
    return out


def make_options(kind: str, values: dict[str, Any] | BaseModel | None = None) -> BaseModel:
    """``kind``'s Options from a dict of its keys (other estimators' keys are ignored)."""
    cls = options_model(kind)
    if isinstance(values, cls):
        return values
    if isinstance(values, BaseModel):
        values = values.model_dump()
    mine = {k: v for k, v in (values or {}).items() if k in cls.model_fields}
    try:
        return cls(**mine)
    except ValidationError as err:
        e = err.errors()[0]
        loc = ".".join(str(p) for p in e.get("loc", ()))
        raise InputError(e.get("msg", "invalid"), field=loc, value=e.get("input")) from None


def build(kind: str, options: Any = None, **overrides: Any) -> Estimator:
    """Estimator ``kind`` built from its options (a dict or Options) and keyword overrides."""
    mod = module(kind)
    known = set(inspect.signature(mod.build).parameters) - {"options"}
    for name in overrides:
        if name not in known:
            raise InputError(
                f"not an option of the {kind.upper()} (its options: {', '.join(sorted(known))})",
                field=name,
                value=overrides[name],
            )
    return mod.build(make_options(kind, options), **overrides)
