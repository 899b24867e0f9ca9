"""How a measurement relates to the state: the measurement model shared by the sensors that
make measurements and the estimators that fuse them (Eq. 4 and beyond).

On the ground floor of the package (``docs/architecture.md``, "Layers"): the sensor types
(:mod:`urbannav.sensors.types`) build :class:`MeasModel` values and the estimators
(:mod:`urbannav.filters`) consume them, so neither needs the other.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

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
