"""Vision optical flow (Sec. III.D, Eqs. 5-6): one camera per mount measures ``V_T``.

``z = V_T + v`` (a selection, like Eq. 4) with the sigma of Eqs. 5-6,

    W = L d / f,   d = HR * pixel_pitch                                   (Eq. 5)
    sigma_OF = sigma_px * FR * W / HR = sigma_px * FR * L * pixel_pitch / f   (Eq. 6)

``L`` the distance to the wall on the camera's own side (``mount``). No measurement without a
wall in range, outside the class availability, or (``in_intersection = "drop"``) in an
intersection. The flow measures motion relative to the walls, i.e. ground-relative: in still
air ``z = V_T``; with a ``[wind]`` the engine measures the ground speed ``|v_g|``
(:func:`ground_relative`, :mod:`urbannav.wind.ground`).

Traced settings: ``pixel_sigma`` (the true one, and the filter's), the flow scale
``FR pixel_pitch / f`` and ``max_range_m`` are engine inputs (``NoiseParams.options``,
:class:`VisionOptions`, :func:`traced_options`), as GNSS's are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import jax.numpy as jnp
import numpy as np
from pydantic import Field

from urbannav.errors import InputError
from urbannav.measurement import MeasModel
from urbannav.sensors import catalogue
from urbannav.sensors.types import Resolved, nested
from urbannav.sensors.types.base import SensorModel, class_index

#: the camera's scenario keys (Eqs. 5-6; catalogue defaults when omitted)
SCHEMA: dict[str, tuple[Any, Any]] = {
    "mount": (Literal["left", "right"] | None, Field(None, description="vision: wing mount")),
    "max_range_m": (float | None, Field(None, gt=0, description="vision: no flow beyond")),
    "in_intersection": (
        Literal["drop", "keep"] | None,
        Field(None, description="vision: drop or keep the flow in intersections"),
    ),
    "pixel_sigma": (float | None, Field(None, gt=0, description="vision: px/frame (Table 4)")),
    "focal_length_mm": (float | None, Field(None, gt=0)),
    "pixel_pitch_um": (float | None, Field(None, gt=0)),
    "resolution_px": (int | None, Field(None, gt=0)),
    "frame_rate_hz": (float | None, Field(None, gt=0, description="FR of Eq. 6")),
}
FIELDS: tuple[str, ...] = tuple(SCHEMA)


def check(section) -> tuple[str, str] | None:
    """Schema-level rule: a camera needs a mount."""
    if section.mount is None:
        return "mount", 'a vision sensor needs mount = "left" or "right"'
    return None


@dataclass(frozen=True)
class VisionParams:
    """Static optical-flow parameters of one camera (Eqs. 5-6)."""

    mount: str
    max_range_m: float
    drop_in_intersection: bool
    pixel_sigma: float
    filter_pixel_sigma: float
    focal_length_mm: float
    pixel_pitch_um: float
    resolution_px: int
    frame_rate_hz: float

    @property
    def flow_scale(self) -> float:
        """FR * pixel_pitch / f (1/s): sigma_OF = pixel_sigma * flow_scale * L (Eqs. 5-6)."""
        return self.frame_rate_hz * self.pixel_pitch_um * 1e-6 / (self.focal_length_mm * 1e-3)


class VisionOptions(NamedTuple):
    """A camera's traced settings (``NoiseParams.options``; Eqs. 5-6): the true ones in the
    true parameters, the filter's ``pixel_sigma`` in the filter's."""

    pixel_sigma: Any  #: (), sigma_OF_pixels, px/frame
    flow_scale: Any  #: (), FR * pixel_pitch / f (1/s): sigma = pixel_sigma * flow_scale * L
    max_range_m: Any  #: (), no measurement beyond this wall distance


def traced_options(inst, dtype, filter: bool = False) -> VisionOptions:
    """The camera's :class:`VisionOptions` as arrays of ``dtype`` (the filter's
    ``pixel_sigma`` when ``filter``)."""
    v: VisionParams = inst.extra
    return VisionOptions(
        pixel_sigma=jnp.asarray(v.filter_pixel_sigma if filter else v.pixel_sigma, dtype),
        flow_scale=jnp.asarray(v.flow_scale, dtype),
        max_range_m=jnp.asarray(v.max_range_m, dtype),
    )


def _positive(value: Any, field_: str, *, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError("must be a number", field=field_, value=value) from None
    if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
        raise InputError("must be a positive number", field=field_, value=value)
    return v


def vision_params(cfg, rate_hz: float, prefix: str) -> VisionParams:
    cam = catalogue.camera()
    if cfg.mount not in ("left", "right"):
        raise InputError(
            'a vision sensor needs mount = "left" or "right"',
            field=f"{prefix}.mount",
            value=cfg.mount,
        )
    policy = cam.in_intersection if cfg.in_intersection is None else cfg.in_intersection
    if policy not in ("keep", "drop"):
        raise InputError(
            'must be "keep" or "drop"', field=f"{prefix}.in_intersection", value=policy
        )

    def pick(name: str, default: float, *, allow_inf: bool = False) -> float:
        v = getattr(cfg, name)
        return _positive(default if v is None else v, f"{prefix}.{name}", allow_inf=allow_inf)

    px = pick("pixel_sigma", cam.pixel_sigma)
    if "pixel_sigma" in cfg.noise:
        px = _positive(cfg.noise["pixel_sigma"], f"{prefix}.noise.pixel_sigma")
    fpx = px
    if "pixel_sigma" in cfg.filter_noise:
        fpx = _positive(cfg.filter_noise["pixel_sigma"], f"{prefix}.filter_noise.pixel_sigma")
    res = pick("resolution_px", cam.resolution_px)
    if res != int(res):
        raise InputError("must be a whole number", field=f"{prefix}.resolution_px", value=res)
    return VisionParams(
        mount=cfg.mount,
        max_range_m=pick("max_range_m", cam.max_range_m, allow_inf=True),
        drop_in_intersection=policy == "drop",
        pixel_sigma=px,
        filter_pixel_sigma=fpx,
        focal_length_mm=pick("focal_length_mm", cam.focal_length_mm),
        pixel_pitch_um=pick("pixel_pitch_um", cam.pixel_pitch_um),
        resolution_px=int(res),
        frame_rate_hz=pick("frame_rate_hz", rate_hz),
    )


def configure(cfg, d, rate_hz: float, prefix: str) -> Resolved:
    """Camera parameters; the class table is ones (the sigma follows Eqs. 5-6 at run time)."""
    for which in ("noise", "filter_noise"):
        for key, value in getattr(cfg, which).items():
            if key != "pixel_sigma":
                raise InputError(
                    "not a noise of this sensor (a camera's noise is pixel_sigma, Eq. 6)",
                    field=f"{prefix}.{which}.{key}",
                    value=value,
                )
    ones = nested([np.ones((3, 3))])
    return Resolved(d.states, d.idx, ones, ones, vision_params(cfg, float(rate_hz), prefix))


def meas_model(inst) -> MeasModel:
    """``z = V_T``: a selection."""
    return MeasModel(idx=tuple(inst.idx))


def sigma_valid(inst, env, p, dtype):
    """Eq. 6 at the wall distance on the camera's side; valid with a wall in range."""
    v = inst.extra
    o: VisionOptions = p.options
    a, s = class_index(env)
    available = p.available[a, s]
    L = jnp.asarray(env.wall_left_m if v.mount == "left" else env.wall_right_m, dtype)
    wall = jnp.isfinite(L) & (L > 0) & (L <= o.max_range_m)
    valid = available & wall
    if v.drop_in_intersection:
        valid = valid & jnp.logical_not(jnp.asarray(env.in_intersection, bool))
    L_safe = jnp.where(valid, L, jnp.ones_like(L))
    sigma = jnp.reshape(o.pixel_sigma * o.flow_scale * L_safe, (1,))
    return sigma, valid


def ground_relative(inst) -> tuple[bool, ...]:
    """The optical flow of a wall-looking camera measures motion relative to the walls: the
    ground speed (urbannav.wind.ground; equal to ``V_T`` in still air)."""
    return (True,) * len(inst.idx)


class OpticalFlowModel(SensorModel):
    """Vision optical flow: ``z = V_T`` with the sigma of Eqs. 5-6 at the wall distance."""

    SCHEMA = SCHEMA
    FIELDS = FIELDS
    check = staticmethod(check)
    configure = staticmethod(configure)
    meas_model = staticmethod(meas_model)
    sigma_valid = staticmethod(sigma_valid)
    traced_options = staticmethod(traced_options)
    ground_relative = staticmethod(ground_relative)


MODEL = OpticalFlowModel()
