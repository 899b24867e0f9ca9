"""Every sensor model through the engine's acquisition path (issue 30, item 3).

The cases are read at collection time from the sensor catalogue (every ``[types.NAME]`` of
``catalogue.toml``, each naming its model of :data:`urbannav.sensors.types.MODELS`) plus the
variants with an acquisition path of their own (``VARIANTS``), so that a newly registered type
or model is tested by being registered. The suite is built the way the engine builds it
(:func:`urbannav.sensors.suite.build_suite` of a scenario's sections, :func:`urbannav.sensors.suite.
resolve_suite` with the city and the site), the environment is the closed loop's
(:func:`urbannav.sim.closed_loop.environment`), the keys the run's (``run_keys``,
``sensor_key``, ``acquisition_key``) and the acquisition the closed loop's stage 4
(``acquire_diagnostics`` for a sensor with diagnostics, else ``acquire``, with the traced true
and filter :class:`NoiseParams`). Per case and dtype one compiled program draws ``N`` runs at a
fixed true state; the checks:

* shapes and dtypes of ``z``, ``sigma``, ``valid`` and ``aux`` (float32 and float64);
* the same key gives the same ``z`` bit for bit (also in another batch position), different
  run keys or steps differ, the sensor's draws are unchanged by the other sensors of the suite;
* noise statistics, ``w = (z - h(x_true)) / sigma``: per component the sample mean within 4
  standard errors (``1/sqrt(n)``) of 0, the sample variance within 4 (``sqrt(2/(n-1))``) of 1,
  the correlations within 4.5/sqrt(n) of 0. For the Eq. 4 models (``table``, ``otdoa`` table
  mode, ``optical_flow``, ``range``) ``h`` and ``sigma`` are derived here by hand from the
  catalogue's printed values (Tables 4-6, Eqs. 5-6, ``|p - b_j|``); the models that whiten
  their own measurement (``gnss``: the receiver fix or the single differences;
  ``gnss_velocity``: the Doppler velocity; ``otdoa`` geometry: range differences to the reference tower, correlated through it) are checked with
  their own stated covariance: the whitened innovation ``z - h(x_true, aux)`` on the rows that
  carry information, at a line-of-sight position (NLOS reflections, ``nlos = "reflect"``, add
  a deterministic excess path and are not tested here). A model without a by-hand reference
  is checked against its own ``h`` and ``sigma``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from urbannav.config import scenario_from_dict
from urbannav.gnss.site import site_for
from urbannav.measurement import MeasModel
from urbannav.sensors import acquisition as smodels
from urbannav.sensors import catalogue
from urbannav.sensors import noise as snoise
from urbannav.sensors import types as stypes
from urbannav.sensors.noise_params import noise_params
from urbannav.sensors.suite import SensorConfig, build_suite, resolve_suite
from urbannav.sensors.types import baro as baro_type
from urbannav.sensors.types import magnetometer as magnetometer_type
from urbannav.sensors.types.base import SensorModel
from urbannav.sim.closed_loop import environment
from urbannav.sim.montecarlo import run_keys
from urbannav.sim.world import build_city
from urbannav.states import STATE_INDEX

#: the catalogue as printed (paper units), read independently of urbannav.sensors.catalogue
TOML = tomllib.loads((resources.files("urbannav.sensors") / "catalogue.toml").read_text())
UNIT = {"m": 1.0, "m/s": 1.0, "deg": math.pi / 180.0, "deg/s": math.pi / 180.0}
DEG = math.pi / 180.0
#: the models with a drifting error (their stated defaults are in their modules)
DRIFTING = {"baro": baro_type, "magnetometer": magnetometer_type}

N = 2000  # draws per program (one compile per case and dtype)
SEED = 7
K = 500  # the acquisition step (t = 5 s)
CITY = "high-canyon"  # a 20 m street along x_N at x_E = 0, buildings 50..100 m, block 0..150 m
#: in the street of block 0 below every roof (ALT-3, SL-1), heading north: walls 10 m each side
X_STREET = [75.0, 0.0, 40.0, 30.0, 0.05, -0.02, 0.1, 0.05, 0.0, 0.01, -0.02, 0.03]
#: above every roof over the first intersection (ALT-1): open sky, towers in line of sight
X_SKY = [160.0, 0.0, 120.0, 30.0, 0.05, -0.02, 0.1, 0.05, 0.0, 0.01, -0.02, 0.03]
BEACONS = [[100.0, -40.0, 130.0], [-50.0, 60.0, 5.0], [10.0, 10.0, 120.0], [300.0, 0.0, 20.0]]
TOWERS = [[400.0, 0.0, 60.0], [160.0, 400.0, 150.0], [160.0, 0.0, 300.0], [-300.0, 0.0, 200.0]]

#: settings a sensor of a model needs (the rest: catalogue defaults)
NEEDS: dict[str, dict] = {"optical_flow": {"mount": "left"}, "range": {"beacons": BEACONS}}
#: further settings with an acquisition path of their own: (label, settings, true state)
VARIANTS: dict[str, list[tuple[str, dict, list]]] = {
    "optical_flow": [("right", {"mount": "right"}, X_STREET)],
    "otdoa": [("geometry", {"noise_model": "geometry", "towers": TOWERS}, X_SKY)],
    "gnss": [("tight", {"coupling": "tight"}, X_SKY)],
}
#: the true state of a model's catalogue-default case (default: in the street)
POSITION: dict[str, list] = {"gnss": X_SKY, "gnss_velocity": X_SKY}
#: the models whose noise is whitened by the model itself (checked with their own covariance)
WHITENED = {"gnss", "gnss_velocity", ("otdoa", "geometry")}


def _cases() -> list[tuple[str, str, str, dict, list]]:
    """``(case id, sensor type, model, settings, true state)`` for every catalogue type and
    every variant of its model (collection time)."""
    out = []
    for t, spec in TOML["types"].items():
        model = spec.get("model", "table")
        out.append((t, t, model, dict(NEEDS.get(model, {})), POSITION.get(model, X_STREET)))
        for label, opts, x in VARIANTS.get(model, []):
            out.append((f"{t}-{label}", t, model, {**NEEDS.get(model, {}), **opts}, x))
    return out


CASES = _cases()
IDS = [c[0] for c in CASES]
DTYPES = [jnp.float64, jnp.float32]


def _sensor_name(case_id: str) -> str:
    return "s_" + case_id.replace("-", "_")


def _scenario(cases):
    sensors = {_sensor_name(cid): {"type": t, **opts} for cid, t, _, opts, _ in cases}
    return scenario_from_dict(
        {"city": {"preset": CITY}, "guidance": {"alt_m": 40.0}, "sensors": sensors}
    )


_CACHE: dict = {}


def _engine_suite(cases):
    """The resolved suite of a scenario with the sensors of ``cases``, as ``build_model``
    builds it (``build_suite``, then ``resolve_suite`` with the city and the site)."""
    s = _scenario(cases)
    if "city" not in _CACHE:
        _CACHE["city"] = build_city(s)
    city = _CACHE["city"]
    return build_suite(s.sensors, s.montecarlo.dt_s, city=city, site=site_for(s, city))


def _full_suite():
    if "suite" not in _CACHE:
        _CACHE["suite"] = _engine_suite(CASES)
    return _CACHE["suite"]


#: the truth's specific force (m/s^2, body axes) the cases' environment carries for a model that
#: senses it (an IMU; the closed loop computes it from the truth's motion)
F_TEST = [0.8, -0.3, -9.6]


def _env(x):
    """The closed loop's environment at ``x`` (one compile per dtype), with :data:`F_TEST` as
    the specific force."""
    key = ("env", x.dtype.name)
    if key not in _CACHE:
        _CACHE[key] = jax.jit(environment)
    env = _CACHE[key](_CACHE["city"], x)
    return env._replace(specific_force_b=jnp.asarray(F_TEST, x.dtype))


def _program(inst, dtype):
    """``draws(x, env, keys (n,), k, npar, fpar) -> (z, sigma, valid, aux)`` batched over the
    acquisition keys: the closed loop's stage 4 for ``inst`` (one compile per instance and
    dtype; ``inst`` is static and hashable, so an equal instance reuses it)."""
    key = ("program", inst, jnp.dtype(dtype).name)
    if key not in _CACHE:
        diag = bool(smodels.diagnostic_names(inst))
        stateful = smodels.has_state(inst)

        def one(x, env, kk, k, npar, fpar, sk=None):
            if stateful:  # static, as in sensors.stage.sense: the run's state, then one step
                k_state = snoise.state_key(sk)
                st = smodels.init_state(inst, k_state, dtype, npar)
                acq, _ = smodels.acquire_with_state(
                    inst, x, env, kk, snoise.acquisition_key(k_state, k), 1.0, dtype, st,
                    npar, fpar,
                )  # fmt: skip
                return acq
            if diag:  # static, as in closed_loop.sense
                acq, _ = smodels.acquire_diagnostics(inst, x, env, kk, k, dtype, npar, fpar)
                return acq
            return smodels.acquire(inst, x, env, kk, k, dtype, npar, fpar)

        if stateful:  # the sensor's keys too (its state stream)
            _CACHE[key] = jax.jit(jax.vmap(one, in_axes=(None, None, 0, None, None, None, 0)))
            return _CACHE[key]

        _CACHE[key] = jax.jit(jax.vmap(one, in_axes=(None, None, 0, None, None, None)))
    return _CACHE[key]


def _keys(inst, runs, k):
    """The engine's acquisition keys of ``inst`` at step ``k`` in the runs ``runs``."""
    return jax.vmap(lambda r: snoise.acquisition_key(snoise.sensor_key(r, inst.name), k))(runs)


def _draw(inst, x, dtype, runs=None, k=K):
    runs = run_keys(SEED, 0, N) if runs is None else runs
    x = jnp.asarray(x, dtype)
    env = _env(x)
    f = _program(inst, dtype)
    args = (x, env, _keys(inst, runs, k), jnp.int32(k), noise_params(inst, dtype),
            noise_params(inst, dtype, filter=True))  # fmt: skip
    if smodels.has_state(inst):
        args = (*args, jax.vmap(lambda r: snoise.sensor_key(r, inst.name))(runs))
    return f(*args), env


def _case(case_id):
    return CASES[IDS.index(case_id)]


def _draws(case_id, dtype):
    """``(inst, x (12,), env, (z, sigma, valid, aux))`` of the case (cached)."""
    key = ("draws", case_id, jnp.dtype(dtype).name)
    if key not in _CACHE:
        _, _, _, _, x = _case(case_id)
        inst = _full_suite()[_sensor_name(case_id)]
        out, env = _draw(inst, x, dtype)
        _CACHE[key] = (inst, np.asarray(x, float), env, out)
    return _CACHE[key]


def _is_whitened(model, opts):
    return model in WHITENED or (model, opts.get("noise_model")) in WHITENED


# ---------------------------------------------------------------------------------------
# by-hand references from the printed catalogue
# ---------------------------------------------------------------------------------------


def _printed_sigma(entry, alt, sl):
    """A noise entry of catalogue.toml in SI at class (alt, sl): a value with its unit, or a
    table by class in metres (Table 2 layout)."""
    if "table" in entry:
        tab = TOML["tables"][entry["table"]]
        return float(tab["values"][alt - 1][sl - 1]) * UNIT[tab["unit"]]
    return float(entry["value"]) * UNIT[entry["unit"]]


def _by_hand(sensor_type, model, opts, inst, x, env):
    """``(h (m,), sigma (m,)[, filter sigma (m,)])`` derived here for the Eq. 4 models (the
    true error's sigma; a drifting model's also its filter sigma), ``None`` otherwise."""
    spec = TOML["types"][sensor_type]
    alt, sl = int(env.alt_class), int(env.sl_class)
    if model == "table" or (model == "otdoa" and opts.get("noise_model", "table") == "table"):
        h = np.array([x[STATE_INDEX[s]] for s in spec["states"]])
        sig = np.array([_printed_sigma(spec["noise"][s], alt, sl) for s in spec["states"]])
        return h, sig
    if model == "optical_flow":  # Eqs. 5-6: sigma = s_px FR W / HR, W = L HR pitch / f
        cam = TOML["camera"]
        L = float(env.wall_left_m if opts["mount"] == "left" else env.wall_right_m)
        assert math.isfinite(L) and L <= cam["max_range_m"], "no wall in range: move X_STREET"
        d_m = cam["resolution_px"] * cam["pixel_pitch_um"] * 1e-6  # image width on the sensor
        W = L * d_m / (cam["focal_length_mm"] * 1e-3)  # Eq. 5
        sig = cam["pixel_sigma"] * spec["rate_hz"] * W / cam["resolution_px"]
        return np.array([x[STATE_INDEX["V_T"]]]), np.array([sig])
    if model in DRIFTING:  # white noise plus the run's offset and stationary bias (its module)
        mod = DRIFTING[model]
        h = np.array([x[STATE_INDEX[s]] for s in spec["states"]])
        white = _printed_sigma(spec["noise"][spec["states"][0]], alt, sl)
        d = mod.DEFAULTS
        if model == "baro":
            extra = d["turn_on_sigma_m"] ** 2 + d["bias_sigma_m"] ** 2
        else:  # magnetometer: hard iron, bias, and the disturbance at the nearer wall
            wall = min(float(env.wall_left_m), float(env.wall_right_m))
            dist = d["disturbance_deg"] * math.exp(-wall / d["disturbance_range_m"])
            extra = (d["hard_iron_deg"] ** 2 + d["bias_sigma_deg"] ** 2 + dist**2) * DEG**2
        # the filter's sigma: the white noise only (it does not model the drift)
        return h, np.array([math.sqrt(white**2 + extra)]), np.array([white])
    if model == "inertial":  # the part's datasheet figures, after one period of 1 s
        return _inertial_by_hand(spec, inst, x)
    if model == "range":  # |p - b_j| with the printed 1-sigma
        b = np.asarray(opts["beacons"], float)
        h = np.linalg.norm(x[[0, 1, 2]][None, :] - b, axis=1)
        return h, np.full(len(b), _printed_sigma(spec["noise"]["range"], alt, sl))
    return None


def _inertial_by_hand(spec, inst, x):
    """``z = A h + b_to + b_gm + n`` with ``h = [F_TEST, p, q, r]`` at the first sample (the
    random walks start at zero): per component the variance ``sigma_to^2 + sigma_gm^2 + N^2 /
    T`` (``T = 1 s``, the suite's period) plus ``(A - I) h``'s, ``A = (I + S)(I + M)``:
    ``s_i^2 h_i^2 + (1 + s_i^2) m_i^2 sum_{j != i} h_j^2``, from the catalogue part's printed
    figures (imu_parts.toml, read here; g = 9.80665 for micro-g). The filter's stated sigma is
    the white noise's, ``N / sqrt(T)``."""
    parts = tomllib.loads((resources.files("urbannav.ins") / "imu_parts.toml").read_text())
    name = next(k for k, v in parts["parts"].items() if v["name"] == inst.extra.spec.name)
    e = parts["parts"][name]
    g0 = 9.80665
    ug = 1e-6 * g0
    dps = math.pi / 180.0
    acc = dict(
        n=e["accel_noise_density_ug_rthz"] * ug, gm=e["accel_bias_instability_ug"] * ug,
        to=e["accel_turn_on_bias_mg"] * 1e-3 * g0, s=e["accel_scale_factor_ppm"] * 1e-6,
        m=e["accel_misalignment_mrad"] * 1e-3,
    )  # fmt: skip
    gyr = dict(
        n=e["gyro_noise_density_dps_rthz"] * dps, gm=e["gyro_bias_instability_dph"] * dps / 3600,
        to=e["gyro_turn_on_bias_dps"] * dps, s=e["gyro_scale_factor_ppm"] * 1e-6,
        m=e["gyro_misalignment_mrad"] * 1e-3,
    )  # fmt: skip
    # the catalogue's Gauss-Markov sigma from the Allan floor B: 0.664 B / 0.6174 (its header)
    for d in (acc, gyr):
        d["gm"] = 0.664 * d["gm"] / 0.6174
    h = np.concatenate([F_TEST, x[[STATE_INDEX[s] for s in ("p", "q", "r")]]])
    var, white = [], []
    for tri, d in ((h[:3], acc), (h[3:], gyr)):
        for i in range(3):
            others = float(np.sum(tri**2) - tri[i] ** 2)
            mis = d["s"] ** 2 * tri[i] ** 2 + (1 + d["s"] ** 2) * d["m"] ** 2 * others
            var.append(d["to"] ** 2 + d["gm"] ** 2 + d["n"] ** 2 + mis)
            white.append(d["n"])
    return h, np.sqrt(var), np.asarray(white)


def _expected_m(sensor_type, model, opts):
    """The number of components by hand (None where it is the receiver's own choice)."""
    if model == "table" or (model == "otdoa" and opts.get("noise_model", "table") == "table"):
        return len(TOML["types"][sensor_type]["states"])
    if model == "optical_flow":
        return 1
    if model == "range":
        return len(opts["beacons"])
    if model == "otdoa":
        return len(opts["towers"])
    if model == "gnss":
        return 12  # max_sats default, fewer than the satellites of the nominal GPS almanac
    if model == "gnss_velocity":
        return 3  # v_N, v_E, v_D
    if model == "inertial":
        return 6  # f_b (3), w_b (3)
    return None


def _used_rows(aux, m):
    """Rows that carry information: ``aux.rows`` where the model says (whitened models), else
    every row."""
    rows = getattr(aux, "rows", None)
    if rows is None:
        return np.ones(m, bool)
    rows = np.asarray(rows)
    assert np.all(rows == rows[0]), "the used rows vary between draws at a fixed state"
    return rows[0]


# ---------------------------------------------------------------------------------------
# tests
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", list(stypes.MODELS))
def test_every_registered_model_has_a_catalogue_type(model):
    """Every registered model is reached by some catalogue type, so the cases cover it."""
    assert model in {c[2] for c in CASES}, f"no [types.*] in catalogue.toml uses model {model!r}"


@pytest.mark.parametrize("model", list(stypes.MODELS))
def test_every_registered_model_is_a_sensor_model_instance(model):
    """The registry holds instances of concrete :class:`SensorModel` subclasses (the one base
    class of the plugin point), with their scenario keys declared consistently."""
    m = stypes.model(model)
    assert isinstance(m, SensorModel) and type(m) is not SensorModel
    assert not getattr(type(m), "__abstractmethods__", frozenset())
    assert set(m.SCHEMA) <= set(m.FIELDS)
    assert stypes.model(model) is m  # one instance per name
    # the suite binds the city only for the models that declare they need it
    # (:func:`urbannav.sensors.suite.resolve_suite`): one that binds something says so
    overrides_resolve = type(m).resolve is not SensorModel.resolve
    assert overrides_resolve == m.needs_city, (model, overrides_resolve, m.needs_city)


@pytest.mark.parametrize("case_id", IDS)
def test_own_acquisition_flag_matches_the_model(case_id):
    """``has_own_acquisition`` is true exactly for the models that whiten their own measurement
    (this file's list: GNSS, GNSS velocity, OTDOA geometry), and then ``measure`` gives an
    acquisition; otherwise ``measure`` gives None (the Eq. 4 path)."""
    _, _, model, opts, _ = _case(case_id)
    inst = _full_suite()[_sensor_name(case_id)]
    m = stypes.model(model)
    assert m.has_own_acquisition(inst) == _is_whitened(model, opts)
    dtype = jnp.float32
    x = jnp.asarray(X_SKY, dtype)
    env = smodels.make_env(1, 1, jnp.asarray(jnp.inf, dtype), jnp.asarray(jnp.inf, dtype))
    npar, fpar = noise_params(inst, dtype), noise_params(inst, dtype, filter=True)
    key = jax.random.PRNGKey(0)
    out = jax.eval_shape(lambda: m.measure(inst, x, env, key, jnp.int32(0), dtype, npar, fpar))
    assert (out is not None) == m.has_own_acquisition(inst)


class _Altimeter(SensorModel):
    """A minimal new model (this test's): ``z = h + v``, a constant 2 m sigma, the class
    availability; every optional hook left at its default."""

    SIGMA_M = 2.0

    def configure(self, cfg, d, rate_hz, prefix):
        table = stypes.nested([np.full((3, 3), self.SIGMA_M)])
        return stypes.Resolved(("h",), (STATE_INDEX["h"],), table, table)

    def meas_model(self, inst):
        return MeasModel(idx=tuple(inst.idx))

    def sigma_valid(self, inst, env, p, dtype):
        return p.sigma_table[:, 0, 0], p.available[0, 0]


class _Beeper(_Altimeter):
    """A minimal model with an acquisition of its own: ``z = h`` exactly, valid."""

    def has_own_acquisition(self, inst):
        return True

    def measure(self, inst, x_true, env, key, k, dtype, params, filter_params):
        z = jnp.asarray(x_true, dtype)[jnp.asarray(inst.idx)]
        return z, jnp.ones((1,), dtype), jnp.asarray(True), ()


def _register(monkeypatch, name, model):
    """Register ``model`` as ``name`` and a catalogue type ``toy_<name>`` that names it (the
    ``gps`` type's rate and delay)."""
    monkeypatch.setitem(stypes.MODELS, name, model)
    base_defaults, base_types = catalogue.defaults, catalogue.sensor_types
    toy = f"toy_{name}"

    def defaults(t):
        if t == toy:
            return dataclasses.replace(base_defaults("gps"), type=toy, model=name)
        return base_defaults(t)

    monkeypatch.setattr(catalogue, "defaults", defaults)
    monkeypatch.setattr(catalogue, "sensor_types", lambda: (*base_types(), toy))
    return toy


def test_a_new_registered_model_gets_through_configure_and_measure(monkeypatch):
    """A new subclass, registered (monkeypatched registry), is built, resolved and acquired by
    the engine's generic path: Eq. 4 with its own ``sigma_valid``; the draws of ``N`` keys have
    mean 0 and variance 1 in units of its stated 2 m within 4 standard errors."""
    toy = _register(monkeypatch, "toy_altimeter", _Altimeter())
    suite = build_suite([SensorConfig(name="alt", type=toy)], 0.01)
    suite = resolve_suite(suite, city=None)  # default resolve: identity
    (inst,) = suite
    assert inst.model == "toy_altimeter" and inst.m == 1
    assert smodels.diagnostic_names(inst) == () and not smodels.own_acquisition(inst)
    assert smodels.aux_template(inst, jnp.float64) == ()
    dtype = jnp.float64
    x = jnp.asarray(X_STREET, dtype)
    env = smodels.make_env(3, 1)
    keys = jax.random.split(jax.random.PRNGKey(SEED), N)
    z, sig, valid, aux = jax.vmap(
        lambda kk: smodels.acquire(inst, x, env, kk, jnp.int32(K), dtype)
    )(keys)
    assert z.shape == (N, 1) and z.dtype == dtype and aux == ()
    np.testing.assert_array_equal(np.asarray(sig), _Altimeter.SIGMA_M)
    assert bool(np.all(np.asarray(valid)))
    w = (np.asarray(z, float)[:, 0] - X_STREET[STATE_INDEX["h"]]) / _Altimeter.SIGMA_M
    assert abs(w.mean()) < 4 / math.sqrt(N)
    assert abs(w.var(ddof=1) - 1) < 4 * math.sqrt(2 / (N - 1))


def test_a_new_model_with_its_own_acquisition_is_used(monkeypatch):
    """With ``has_own_acquisition`` the engine takes the model's ``measure`` (here: ``z = h``
    without noise)."""
    toy = _register(monkeypatch, "toy_beeper", _Beeper())
    (inst,) = build_suite([SensorConfig(name="beep", type=toy)], 0.01)
    assert smodels.own_acquisition(inst)
    dtype = jnp.float64
    x = jnp.asarray(X_STREET, dtype)
    z, sig, valid, aux = smodels.acquire(
        inst, x, smodels.make_env(3, 1), jax.random.PRNGKey(0), 0, dtype
    )
    assert float(z[0]) == X_STREET[STATE_INDEX["h"]] and bool(valid) and aux == ()


def test_the_true_states_are_where_the_cases_need_them():
    """The street state: ALT-3 (below the shortest roof, 50 m), SL-1, walls 10 m on either side
    (the 20 m street), so that class-dependent tables and Eq. 6 are exercised; the sky state:
    ALT-1 (above the tallest roof, 100 m)."""
    _full_suite()
    e = _env(jnp.asarray(X_STREET, jnp.float64))
    assert (int(e.alt_class), int(e.sl_class)) == (3, 1)
    np.testing.assert_allclose([float(e.wall_left_m), float(e.wall_right_m)], 10.0, rtol=1e-9)
    assert int(_env(jnp.asarray(X_SKY, jnp.float64)).alt_class) == 1


@pytest.mark.parametrize("dtype", DTYPES, ids=["float64", "float32"])
@pytest.mark.parametrize("case_id", IDS)
def test_shapes_and_dtypes(case_id, dtype):
    _, t, model, opts, _ = _case(case_id)
    inst, _, _, (z, sigma, valid, aux) = _draws(case_id, dtype)
    m = inst.m
    want_m = _expected_m(t, model, opts)
    if want_m is not None:
        assert m == want_m
    assert z.shape == (N, m) and sigma.shape == (N, m) and valid.shape == (N,)
    assert z.dtype == dtype and sigma.dtype == dtype and valid.dtype == jnp.bool_
    # aux: the engine's template (what the delay line stores), batched over the draws
    tmpl = smodels.aux_template(inst, dtype)
    assert jax.tree_util.tree_structure(aux) == jax.tree_util.tree_structure(tmpl)
    for leaf, t_leaf in zip(
        jax.tree_util.tree_leaves(aux), jax.tree_util.tree_leaves(tmpl), strict=True
    ):
        assert leaf.shape == (N, *t_leaf.shape) and leaf.dtype == t_leaf.dtype
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert leaf.dtype == dtype
    assert bool(np.all(np.asarray(valid))), "no measurement at the case's true state"
    assert np.all(np.isfinite(np.asarray(z))) and np.all(np.asarray(sigma) > 0)


@pytest.mark.parametrize("case_id", IDS)
def test_same_key_same_bits_other_keys_differ(case_id):
    dtype = jnp.float64
    _, _, _, _, x = _case(case_id)
    inst, _, _, (z, _, _, aux) = _draws(case_id, dtype)
    z = np.asarray(z)
    used = _used_rows(aux, inst.m)
    # the same run keys again, and in reverse batch order: bit for bit
    runs = run_keys(SEED, 0, N)
    (z2, *_), _ = _draw(inst, x, dtype, runs)
    np.testing.assert_array_equal(np.asarray(z2), z)
    (z3, *_), _ = _draw(inst, x, dtype, runs[::-1])
    np.testing.assert_array_equal(np.asarray(z3)[::-1], z)
    # different run keys: every used component of every draw differs from its neighbour's
    assert np.all(z[1:, used] != z[:-1, used])
    # another step (another acquisition key): different draws
    (z4, *_), _ = _draw(inst, x, dtype, runs, k=K + 1)
    assert np.all(np.asarray(z4)[:, used] != z[:, used])


@pytest.mark.parametrize("case_id", IDS)
def test_stream_unchanged_by_the_other_sensors(case_id):
    """The sensor alone in its scenario draws what it draws among every other sensor (its
    stream is keyed by its name: urbannav.sensors.noise)."""
    dtype = jnp.float64
    c = _case(case_id)
    inst, _, _, (z, *_) = _draws(case_id, dtype)
    alone = _engine_suite([c])
    assert len(alone) == 1 and len(_full_suite()) == len(CASES)
    assert alone[0] == inst
    (z1, *_), _ = _draw(alone[0], c[4], dtype)
    np.testing.assert_array_equal(np.asarray(z1), np.asarray(z))


@pytest.mark.parametrize("dtype", DTYPES, ids=["float64", "float32"])
@pytest.mark.parametrize("case_id", IDS)
def test_noise_statistics_against_the_stated_sigma(case_id, dtype):
    _, t, model, opts, _ = _case(case_id)
    inst, x, env, (z, sigma, valid, aux) = _draws(case_id, dtype)
    z = np.asarray(z, float)
    sigma = np.asarray(sigma, float)
    ref = _by_hand(t, model, opts, inst, x, env)
    if ref is None:
        # the model's own h (x_true, aux) and whitening: N(0, I) on the used rows
        xt = jnp.asarray(x, dtype)
        h = np.asarray(jax.vmap(lambda a: inst.meas_model().predict(xt, a))(aux), float)
        used = _used_rows(aux, inst.m)
        if _is_whitened(model, opts):
            np.testing.assert_array_equal(sigma[:, used], 1.0)  # whitened: unit sigma
            np.testing.assert_array_equal(z[:, ~used], 0.0)  # rows without information
            assert used.sum() >= 3
        w = ((z - h) / sigma)[:, used]
    else:
        h_ref, sig_ref, *filt = ref
        # the filter's sigma the engine stores equals the true one by default: the printed one
        # (a drifting sensor's: its white noise)
        sig_f = filt[0] if filt else sig_ref
        np.testing.assert_allclose(sigma, np.broadcast_to(sig_f, sigma.shape), rtol=1e-6)
        h_model = np.asarray(inst.meas_model().predict(jnp.asarray(x)), float)
        if smodels.senses_specific_force(inst):  # the model's h is the quasi-static one
            h_model, h_ref_cmp = h_model[3:], h_ref[3:]  # ... whose rates are the truth's
        else:
            h_ref_cmp = h_ref
        np.testing.assert_allclose(h_model, h_ref_cmp, rtol=1e-12, atol=1e-9)
        w = (z - h_ref) / sig_ref
    n = w.shape[0]
    mean = w.mean(axis=0)
    var = w.var(axis=0, ddof=1)
    se_mean, se_var = 1.0 / math.sqrt(n), math.sqrt(2.0 / (n - 1))
    stats = f"mean {mean} (4 s.e. {4 * se_mean:.3f}), variance {var} (4 s.e. {4 * se_var:.3f})"
    assert np.all(np.abs(var - 1) < 4 * se_var), stats
    assert np.all(np.abs(mean) < 4 * se_mean), stats
    if w.shape[1] > 1:
        corr = np.corrcoef(w, rowvar=False)[~np.eye(w.shape[1], dtype=bool)]
        assert np.all(np.abs(corr) < 4.5 / math.sqrt(n)), f"correlations up to {abs(corr).max()}"


def _has_diagnostics(case) -> bool:
    """Whether the case's sensor records diagnostics (set-up only, no city needed)."""
    cid, t, _, opts, _ = case
    cfg = SensorConfig(name=_sensor_name(cid), type=t, **opts)
    return bool(smodels.diagnostic_names(build_suite([cfg], 0.01)[0]))


DIAG_IDS = [c[0] for c in CASES if _has_diagnostics(c)]


@pytest.mark.parametrize("case_id", DIAG_IDS)
def test_engine_acquisition_with_diagnostics_equals_acquire(case_id):
    """The closed loop acquires a sensor with diagnostics through ``acquire_diagnostics``; its
    measurement is the one ``acquire`` gives (same key, same step; to rounding: the two are
    different compiled programs)."""
    dtype = jnp.float64
    inst, x, env, out = _draws(case_id, dtype)
    n = 16
    keys = _keys(inst, run_keys(SEED, 0, N), K)[:n]
    npar, fpar = noise_params(inst, dtype), noise_params(inst, dtype, filter=True)
    xt = jnp.asarray(x, dtype)
    f = jax.jit(jax.vmap(lambda kk: smodels.acquire(inst, xt, env, kk, K, dtype, npar, fpar)))
    got = f(keys)
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(out), strict=True):
        a, b = np.asarray(a), np.asarray(b)[:n]
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        else:
            np.testing.assert_array_equal(a, b)
