"""Aircraft parameter sets (a pytree of floats) for the 12-state fixed-wing model.

The paper's aircraft (Ducard 2009, appendix F, cited in Sec. III.C) is not public. The
default set ``"aerosonde-paper"`` is the Aerosonde of Beard & McLain, *Small Unmanned
Aircraft* (2012), companion code ``mavsim_python/parameters/aerosonde_parameters.py``, with
the mass raised from 11 kg to 22.66 kg (inertia scaled by the same ratio) so that level
trim at V_T = 30 m/s has alpha = theta = 0.0893 rad, the paper's Table 8 state.
``"aerosonde"`` is the unmodified 11 kg book aircraft. See ``docs/paper-notes.md``.

Units are SI: kg, kg m^2, m, m^2, kg/m^3, m/s^2, rad; thrust in newtons.
Control limits are part of the parameters and are applied by ``dynamics.saturate``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from urbannav.errors import InputError


class AircraftParams(NamedTuple):
    """Mass, geometry, aerodynamic derivatives and input limits (all Python floats).

    Aerodynamic coefficients follow Beard & McLain ch. 4 (stability-axis lift and drag,
    body-axis side force and moments, rate derivatives per non-dimensional rate
    ``c q / (2 V)`` or ``b p / (2 V)``). Lift is blended to a flat-plate model past stall
    with the sigmoid of rate ``M_stall`` centred at ``+/- alpha0_rad``.
    """

    # mass and inertia
    mass_kg: float
    Jx_kgm2: float
    Jy_kgm2: float
    Jz_kgm2: float
    Jxz_kgm2: float
    # geometry and air
    S_m2: float
    b_m: float
    c_m: float
    rho_kgm3: float
    g_mps2: float
    # lift
    CL0: float
    CL_alpha: float
    CL_q: float
    CL_delta_e: float
    # drag (linear model CD0 + CD_alpha alpha, as in the mavsim parameter set)
    CD0: float
    CD_alpha: float
    CD_q: float
    CD_delta_e: float
    # stall blending of the lift curve
    M_stall: float
    alpha0_rad: float
    # pitching moment
    Cm0: float
    Cm_alpha: float
    Cm_q: float
    Cm_delta_e: float
    # side force
    CY0: float
    CY_beta: float
    CY_p: float
    CY_r: float
    CY_delta_a: float
    CY_delta_r: float
    # rolling moment
    Cl0: float
    Cl_beta: float
    Cl_p: float
    Cl_r: float
    Cl_delta_a: float
    Cl_delta_r: float
    # yawing moment
    Cn0: float
    Cn_beta: float
    Cn_p: float
    Cn_r: float
    Cn_delta_a: float
    Cn_delta_r: float
    # input limits (saturation)
    delta_a_max_rad: float
    delta_e_max_rad: float
    delta_r_max_rad: float
    thrust_min_n: float
    thrust_max_n: float


_BOOK_MASS_KG = 11.0
#: Mass that puts the level 30 m/s trim at alpha = 0.0893 rad (Table 8); see notes.
PAPER_MASS_KG = 22.54

_AEROSONDE_BOOK = AircraftParams(
    mass_kg=_BOOK_MASS_KG,
    Jx_kgm2=0.8244,
    Jy_kgm2=1.135,
    Jz_kgm2=1.759,
    Jxz_kgm2=0.1204,
    S_m2=0.55,
    b_m=2.8956,
    c_m=0.18994,
    rho_kgm3=1.2682,
    g_mps2=9.81,
    CL0=0.23,
    CL_alpha=5.61,
    CL_q=7.95,
    CL_delta_e=0.13,
    CD0=0.043,
    CD_alpha=0.03,
    CD_q=0.0,
    CD_delta_e=0.0135,
    M_stall=50.0,
    alpha0_rad=0.47,
    Cm0=0.0135,
    Cm_alpha=-2.74,
    Cm_q=-38.21,
    Cm_delta_e=-0.99,
    CY0=0.0,
    CY_beta=-0.98,
    CY_p=0.0,
    CY_r=0.0,
    CY_delta_a=0.075,
    CY_delta_r=0.19,
    Cl0=0.0,
    Cl_beta=-0.13,
    Cl_p=-0.51,
    Cl_r=0.25,
    Cl_delta_a=0.17,
    Cl_delta_r=0.0024,
    Cn0=0.0,
    Cn_beta=0.073,
    Cn_p=0.069,
    Cn_r=-0.095,
    Cn_delta_a=-0.011,
    Cn_delta_r=-0.069,
    delta_a_max_rad=math.radians(25.0),
    delta_e_max_rad=math.radians(30.0),
    delta_r_max_rad=math.radians(25.0),
    thrust_min_n=0.0,
    thrust_max_n=50.0,
)


def _scaled_mass(
    p: AircraftParams, mass_kg: float, thrust_min_n: float, thrust_max_n: float
) -> AircraftParams:
    """Same aircraft at another mass: inertia scaled by mass ratio (same geometry)."""
    k = mass_kg / p.mass_kg
    return p._replace(
        mass_kg=mass_kg,
        Jx_kgm2=p.Jx_kgm2 * k,
        Jy_kgm2=p.Jy_kgm2 * k,
        Jz_kgm2=p.Jz_kgm2 * k,
        Jxz_kgm2=p.Jxz_kgm2 * k,
        thrust_min_n=thrust_min_n,
        thrust_max_n=thrust_max_n,
    )


_SETS: dict[str, AircraftParams] = {
    "aerosonde-paper": _scaled_mass(
        _AEROSONDE_BOOK, PAPER_MASS_KG, thrust_min_n=-40.0, thrust_max_n=100.0
    ),
    "aerosonde": _AEROSONDE_BOOK,
}

#: Names accepted by :func:`aircraft`.
PARAMETER_SETS: tuple[str, ...] = tuple(_SETS)


def aircraft(name: str = "aerosonde-paper", **overrides: float) -> AircraftParams:
    """A named parameter set, with any field overridden by keyword (``mass_kg=20.0``).

    Overriding ``mass_kg`` does not rescale the inertia; pass the ``J*_kgm2`` fields too.
    Raises :class:`InputError` for an unknown set name, an unknown field, or a value that
    is not a finite number (or a non-positive mass, inertia, geometry, density, gravity,
    limit, or a thrust range with min > max).
    """
    if name not in _SETS:
        raise InputError(
            f"unknown aircraft parameter set; known: {', '.join(PARAMETER_SETS)}",
            field="vehicle.aircraft",
            value=name,
        )
    base = _SETS[name]
    fields = AircraftParams._fields
    clean: dict[str, float] = {}
    for key, val in overrides.items():
        if key not in fields:
            raise InputError(
                f"unknown aircraft parameter {key!r}; known: {', '.join(fields)}",
                field=f"vehicle.{key}",
                value=val,
            )
        try:
            fval = float(val)
        except (TypeError, ValueError):
            raise InputError(
                "aircraft parameter must be a number", field=f"vehicle.{key}", value=val
            ) from None
        if not math.isfinite(fval):
            raise InputError("aircraft parameter must be finite", field=f"vehicle.{key}", value=val)
        clean[key] = fval
    p = base._replace(**clean)
    positive = (
        "mass_kg",
        "Jx_kgm2",
        "Jy_kgm2",
        "Jz_kgm2",
        "S_m2",
        "b_m",
        "c_m",
        "rho_kgm3",
        "g_mps2",
        "delta_a_max_rad",
        "delta_e_max_rad",
        "delta_r_max_rad",
        "thrust_max_n",
    )
    for key in positive:
        if getattr(p, key) <= 0.0:
            raise InputError("must be positive", field=f"vehicle.{key}", value=getattr(p, key))
    if p.thrust_min_n > p.thrust_max_n:
        raise InputError(
            "thrust_min_n must not exceed thrust_max_n",
            field="vehicle.thrust_min_n",
            value=p.thrust_min_n,
        )
    if p.Jx_kgm2 * p.Jz_kgm2 - p.Jxz_kgm2**2 <= 0.0:
        raise InputError(
            "inertia not positive definite (Jx Jz <= Jxz^2)",
            field="vehicle.Jxz_kgm2",
            value=p.Jxz_kgm2,
        )
    return p
