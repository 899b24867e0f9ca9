"""The aircraft of Sec. III.C: parameters, nonlinear dynamics, RK4, trim, LQR and guidance.

Modules: ``params`` (AircraftParams, aircraft), ``dynamics`` (derivatives, saturate),
``integrate`` (rk4_step), ``trim`` (trim), ``lqr`` (linearise, lqr_gain, full_gain),
``guidance`` (plan, control). See ``docs/architecture.md``.
"""

from urbannav.vehicle.params import PARAMETER_SETS, AircraftParams, aircraft

__all__ = ["PARAMETER_SETS", "AircraftParams", "aircraft"]
