"""Set-up of one closed-loop study: from a validated :class:`Scenario` to arrays and static plans.

NumPy/SciPy are allowed here (trim, Riccati, city geometry); everything returned is either a
static Python description (sensor schedules, filter layout) or an array pytree that the jitted
closed loop takes as an argument (so that scenarios with the same shapes share one compiled
program).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from urbannav.city.generate import PRESETS
from urbannav.city.pad import pad_to
from urbannav.city.routing import plan_for_scenario
from urbannav.config import Scenario
from urbannav.errors import InputError
from urbannav.filters import registry
from urbannav.gnss.site import site_for
from urbannav.sensors.acquisition import never_available, process_input
from urbannav.sensors.noise_params import noise_params
from urbannav.sensors.schedule import Capacity, pad_capacity, without_delay
from urbannav.sensors.schedule import as_array as sched_as_array
from urbannav.sensors.schedule import capacity as sched_capacity
from urbannav.sensors.suite import build_suite, needs_city
from urbannav.sim import streams
from urbannav.sim.fusion import Filter, FusedSensor, check_process_input, make_filter
from urbannav.sim.world import World, WorldCache, build_city, prepare
from urbannav.states import N_STATES, STATE_NAMES
from urbannav.vehicle import guidance, integrate, linearise
from urbannav.vehicle.dispersion import dispersion_arrays
from urbannav.vehicle.dynamics import derivatives
from urbannav.vehicle.params import aircraft
from urbannav.wind import field as air_field
from urbannav.wind import ground as air_ground


class Arrays(NamedTuple):
    """Array inputs of the closed loop (a pytree; leading dims are static shapes).

    x_cmd (n, 12), u_ff (n, 4), K (n, 4, 12): guidance plan per step (Eq. 3);
    x0 (12,) initial true state, P0 (12, 12) initial covariance (Table 8);
    Q (12, 12) filter process noise (Sec. IV.C); Q_truth (12,) truth process-noise variances
    (zero unless ``vehicle.truth_process_noise``); params: aircraft parameter pytree; city: city
    pytree.
    """

    x_cmd: Any
    u_ff: Any
    K: Any
    x0: Any
    P0: Any
    Q: Any
    Q_truth: Any
    params: Any
    city: Any
    #: (n_sensors, 3) int32 ``(period, phase, delay)`` steps of each sensor as the engine uses
    #: them (traced: a study over rates, phases and delays shares one program; Table 4)
    schedules: Any = None
    #: per sensor, ``(true, filter)`` :class:`~urbannav.sensors.noise_params.NoiseParams`
    #: (sigma tables by class, availability, each model's own options; Tables 4-6), traced
    noise: Any = None
    #: the air (urbannav.wind.field.AirArrays) of a scenario with ``[wind]``; None: still air
    air: Any = None
    #: (n_sensors,) int32 analysis-key index of each sensor (traced;
    #: :func:`urbannav.sim.streams.analysis_key_index`); None: the sensor's position
    sensor_keys: Any = None
    #: (n_sensors,) the NIS thresholds of the innovation gates (traced; ``inf`` for a sensor
    #: without one, :func:`urbannav.sensors.suite.gate_threshold`); None when no sensor has one
    gates: Any = None
    #: the true aircraft's per-run draws (:class:`urbannav.vehicle.dispersion.Dispersion`,
    #: traced 1-sigmas) with ``[vehicle.dispersion]``; None: the nominal aircraft (the paper)
    dispersion: Any = None


class Model(NamedTuple):
    """Static description of one closed loop plus its array inputs."""

    scenario: Scenario
    arrays: Arrays
    suite: tuple  #: sensor instances (urbannav.sensors.suite.SensorInstance), canonical order
    schedules: tuple  #: per instance, Schedule as used by the engine (delay 0 in 'acquisition')
    filt: Filter
    mode: str  #: 'clone' | 'acquisition' | 'naive'
    n_steps: int
    dt_s: float
    record_every: int
    dtype: Any
    #: per sensor, the static :class:`~urbannav.sensors.schedule.Capacity` (delay-line entries,
    #: clone slots) the program is compiled for: the schedule's own, or a study's padding
    capacity: tuple = ()
    #: the air's static structure (urbannav.wind.field.AirConfig); None: still air
    air: Any = None


def filter_mode(delay_compensation: bool | str) -> str:
    """``[filter] delay_compensation`` -> fusion mode (Sec. III.E; Tables 9-10 columns)."""
    if delay_compensation == "naive":
        return "naive"
    return "clone" if delay_compensation else "acquisition"


def build_guidance(scenario: Scenario, params, city: Any = None, route: Any = None):
    """Guidance plan (commanded state, feed-forward input, gains per step). ``profile =
    "route"``: :func:`urbannav.city.routing.plan_for_scenario` (route in ``city``, the
    scenario's unpadded city, built if not given; checks); ``route``: the route
    :func:`urbannav.sim.world.prepare` already planned and checked in that city."""

    g = scenario.guidance
    if g.profile == "route":
        city = build_city(scenario) if city is None else city
        return plan_for_scenario(scenario, params, city=city, planned=route)
    return guidance.plan(
        g.profile,
        params=params,
        n_steps=scenario.n_steps + 1,
        dt_s=scenario.montecarlo.dt_s,
        alt_m=g.alt_m,
        airspeed_mps=g.airspeed_mps,
        east_m=g.east_m,
        heading_rad=math.radians(g.heading_deg),
        x_north0_m=scenario.vehicle.initial_state.x_N,
        amplitude_m=g.amplitude_m,
        wavelength_m=g.wavelength_m,
        start=g.start,
        rho_bar=g.rho_bar,
    )


def process_noise(scenario: Scenario) -> np.ndarray:
    """Q (12, 12): ``process_noise * I_12`` (Sec. IV.C) or the given diagonal."""
    f = scenario.filter
    diag = np.asarray(f.process_noise_diag or [f.process_noise] * N_STATES, dtype=float)
    return np.diag(diag)


def check_scenario(
    scenario: Scenario,
    base_dir: str | None = None,
    *,
    world: World | None = None,
    worlds: WorldCache | None = None,
) -> World:
    """Checks beyond the schema that need the subpackages (cheap; no trim, no compile):
    the sensor suite builds (noise keys, whole steps), the aircraft parameter set and overrides
    exist, the city preset/generator/loader is valid (a loader's file must exist), then the
    scenario's :class:`~urbannav.sim.world.World` (:func:`urbannav.sim.world.prepare`: the city
    built, a route planned and checked in it, a route's default duration filled in; or
    ``world`` as already prepared; a scenario whose checks need no city, a preset or a loaded
    city flown on a paper profile, gets a world without one) and what needs it (the record grid
    divides the steps; sensors bound to the city, e.g. range beacons on its antennas). Returns
    the world, whose ``scenario`` the caller goes on with. ``worlds``: the cities and routes
    of a study's points, shared (:class:`~urbannav.sim.world.WorldCache`). Raises
    :class:`InputError` naming the field."""

    suite = build_suite(scenario.sensors, scenario.montecarlo.dt_s)
    est = registry.build(scenario.filter.kind, scenario.filter.options())
    check_process_input(
        est, sum(process_input(i) for i in suite), 14 if scenario.filter.wind == "estimate" else 12
    )
    aircraft(scenario.vehicle.params, **scenario.vehicle.overrides)
    c = scenario.city
    if c.preset is not None:
        if c.preset not in PRESETS:
            raise InputError(
                f"unknown preset (known: {', '.join(PRESETS)})", field="city.preset", value=c.preset
            )
    elif c.generator is None:
        p = Path(c.path)
        if base_dir is not None and not p.is_absolute():
            p = Path(base_dir) / p
        if not (c.loader == "osm" and c.path == "helsinki") and not p.is_file():
            raise InputError("file not found", field="city.path", value=c.path)
    if world is None:  # the city only where a check needs it (a route, bound sensors, a generator)
        needed = (
            scenario.guidance.profile == "route" or needs_city(suite) or c.generator is not None
        )
        world = (
            prepare(scenario, base_dir, cache=worlds)
            if needed
            else World(scenario, None, None, base_dir)
        )
    scenario = world.scenario
    rec = scenario.output.record_every_steps
    if scenario.n_steps % rec:
        raise InputError(
            f"must divide the number of steps ({scenario.n_steps})",
            field="output.record_every_steps",
            value=rec,
        )
    if needs_city(suite):  # e.g. range beacons on the city's antennas: bind them now
        build_suite(
            scenario.sensors,
            scenario.montecarlo.dt_s,
            city=world.city,
            site=site_for(scenario, world.city),
        )
    return world


def process_steps(params, dt: float) -> tuple[Callable, Callable]:
    """The filters' still-air process model (Eq. 7 without ``w``): ``(step_fn, ensemble_step_fn)``,
    each ``(x (12,), u (4,)) -> x_next (12,)``, one RK4 step of ``dt`` seconds.

    ``step_fn`` steps one state: the looped RK4, whose Jacobian (the EKF's ``jacfwd``, Eq. 9) is
    the exact sparse stage chain of :mod:`urbannav.vehicle.linearise`; ``ensemble_step_fn`` is
    the unrolled RK4 (the same step up to rounding), which XLA fuses across the members of an
    ensemble."""

    def step_fn(x, u, _p=params):
        return linearise.rk4_step(x, u, dt, _p)

    def ensemble_step_fn(x, u, _p=params):
        return integrate.rk4_step(derivatives, x, u, dt, _p)

    return step_fn, ensemble_step_fn


def build_model(
    scenario: Scenario,
    *,
    dtype: Any = None,
    record_gain: bool = False,
    plan: Any = None,
    city: Any = None,
    capacity: Any = None,
    pad: Any = None,
    route: Any = None,
) -> Model:
    """Everything the closed loop needs, from a validated scenario.

    ``record_gain``: the ENKF also reports its gain error per sensor (Appendix B).
    ``plan``, ``city``: a guidance plan / city already built for this scenario's ``[guidance]``
    and ``[city]`` (studies that differ only in the filter share them). ``capacity``: per
    sensor name, a :class:`~urbannav.sensors.schedule.Capacity` to pad to (a study's largest,
    :func:`study_capacity`), so that points differing only in rates, phases or delays share
    one compiled program; default each schedule's own. ``pad``: array shapes to pad the city
    to (:func:`urbannav.city.pad.pad_to`, masked: results unchanged) after the route, if any, is
    planned on it, so that points of one structure share a compiled loop. ``route``: the
    route :func:`urbannav.sim.world.prepare` planned in ``city`` (a :class:`World`'s), not
    planned again."""

    mc = scenario.montecarlo
    if dtype is None:
        dtype = jnp.float64 if mc.precision == "float64" else jnp.float32
    n_steps = scenario.n_steps
    rec = scenario.output.record_every_steps
    if n_steps % rec:
        raise InputError(
            f"must divide the number of steps ({n_steps})",
            field="output.record_every_steps",
            value=rec,
        )
    params = aircraft(scenario.vehicle.params, **scenario.vehicle.overrides)
    city = build_city(scenario) if city is None else city
    plan = build_guidance(scenario, params, city, route) if plan is None else plan
    if pad:
        city = pad_to(city, pad)
    suite = build_suite(
        scenario.sensors, scenario.montecarlo.dt_s, city=city, site=site_for(scenario, city)
    )
    mode = filter_mode(scenario.filter.delay_compensation)
    schedules = []
    fused = []
    caps = []
    for inst in suite:
        sch = without_delay(inst.schedule) if mode == "acquisition" else inst.schedule
        schedules.append(sch)
        cap = sched_capacity(sch, clone=mode == "clone")
        if capacity is not None and inst.name in capacity:
            pad = capacity[inst.name]
            # an undelayed sensor stays undelayed (no clone slot): fused at its acquisition
            cap = pad_capacity([cap, pad if cap.slots else pad._replace(slots=0)])
        caps.append(cap)
        fused.append(
            FusedSensor(
                inst.name,
                tuple(inst.idx),
                sch.period_steps,
                sch.phase_steps,
                sch.delay_steps,
                inst.meas_model(),
                slots=cap.slots,
                gated=math.isfinite(inst.gate_nis),
                process_input=process_input(inst),
            )
        )
    x0 = np.asarray(scenario.vehicle.initial_state.as_list(scenario.guidance.alt_m), float)
    sig0 = np.asarray(scenario.vehicle.initial_sigma.as_list(), float)
    P0 = np.diag(sig0**2)
    Q = process_noise(scenario)
    Q_truth = np.diag(Q) if scenario.vehicle.truth_process_noise else np.zeros(N_STATES)
    dt = mc.dt_s

    f = scenario.filter

    step_fn, ensemble_step_fn = process_steps(params, dt)

    air = air_field.build_air(scenario, params, plan.x_cmd, dtype)
    if f.wind == "estimate":  # the horizontal wind as random-walk states (14,)
        sig0 = air_field.WIND_SIGMA0_MPS if f.wind_sigma0_mps is None else f.wind_sigma0_mps
        qw = air_field.WIND_PROCESS_NOISE if f.wind_process_noise is None else f.wind_process_noise
        P0 = air_field.pad_covariance(P0, sig0**2)
        Q = air_field.pad_covariance(Q, qw)
        if f.wind_process == "dryden":  # opt-in: the gusts' random-walk equivalents added
            Q = Q + np.diag(air_field.dryden_process_noise_diag(scenario, params, dt))
        step_fn = air_field.augmented_step(params, dt, integrate.rk4_step_looped)
        ensemble_step_fn = air_field.augmented_step(params, dt, integrate.rk4_step)
        fused = [
            fs._replace(model=air_ground.ground_model(inst, fs.meas_model))
            for fs, inst in zip(fused, suite, strict=True)
        ]

    filt = make_filter(
        f.kind,
        step_fn=step_fn,
        ensemble_step_fn=ensemble_step_fn,
        Q=jnp.asarray(Q, dtype),
        sensors=tuple(fused),
        mode=mode,
        record_gain=record_gain,
        options=f.options(),
        dt_s=dt,
    )

    def cast(a):
        return jnp.asarray(a, dtype)

    arrays = Arrays(
        x_cmd=cast(plan.x_cmd),
        u_ff=cast(plan.u_ff),
        K=cast(plan.K),
        x0=cast(x0),
        P0=cast(P0),
        Q=cast(Q),
        Q_truth=cast(Q_truth),
        params=jax.tree_util.tree_map(cast, params),
        city=city,
        schedules=jnp.asarray(sched_as_array(schedules)),
        noise=tuple(
            (noise_params(inst, dtype), noise_params(inst, dtype, filter=True)) for inst in suite
        ),
        air=None if air is None else air[1],
        sensor_keys=jnp.asarray(
            streams.analysis_key_index([never_available(inst) for inst in suite]), jnp.int32
        ),
        gates=(
            jnp.asarray([inst.gate_nis for inst in suite], dtype)
            if any(math.isfinite(inst.gate_nis) for inst in suite)
            else None
        ),
        dispersion=(
            None
            if (d := scenario.vehicle.dispersion) is None
            else dispersion_arrays(d.relative, d.thrust, d.initial_state, STATE_NAMES, dtype)
        ),
    )
    return Model(
        scenario,
        arrays,
        tuple(suite),
        tuple(schedules),
        filt,
        mode,
        n_steps,
        dt,
        rec,
        dtype,
        capacity=tuple(caps),
        air=None if air is None else air[0],
    )


def study_capacity(scenarios) -> dict[str, Capacity]:
    """Per sensor name, the largest :class:`Capacity` over ``scenarios`` (cheap: builds the
    sensor suites only). Passed to :func:`build_model` as ``capacity``, it gives every point of
    a study that differs only in rates, phases and delays the same compiled program."""
    out: dict[str, list[Capacity]] = {}
    for sc in scenarios:
        mode = filter_mode(sc.filter.delay_compensation)
        for inst in build_suite(sc.sensors, sc.montecarlo.dt_s):
            sch = without_delay(inst.schedule) if mode == "acquisition" else inst.schedule
            out.setdefault(inst.name, []).append(sched_capacity(sch, clone=mode == "clone"))
    return {name: pad_capacity(c) for name, c in out.items()}
