"""Property-based fuzzing of the loader: generated TOML never raises anything but InputError.

Two generators: ``docs``, arbitrary nested tables (almost never a valid scenario, since
``city`` and ``guidance`` are required), and ``scenario_docs``, scenarios built from the
schema's own vocabulary with valid values, half of which then get one mutation (a required
section dropped, an unknown key, or a leaf replaced by a random scalar, which may stay valid).
Each property counts the examples that reached the valid branch and asserts a floor, so a
schema change that makes the generator produce only invalid scenarios fails loudly instead of
letting the round-trip property pass without running.
"""

import string
import tomllib
from collections import Counter

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from urbannav.config import dump_scenario, dumps_toml, scenario_from_dict
from urbannav.errors import InputError

KEYS = [
    "city",
    "preset",
    "generator",
    "guidance",
    "alt_m",
    "sensors",
    "gps",
    "type",
    "rate_hz",
    "delay_s",
    "filter",
    "kind",
    "particles",
    "montecarlo",
    "runs",
    "dt_s",
    "duration_s",
    "noise",
    "x_N",
    "vehicle",
    "initial_state",
    "availability",
    "ALT-3",
]
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet=string.printable, max_size=12),
    st.sampled_from(["open", "gps", "vision", "ekf", "enkf", "left", "high-canyon"]),
)
keys = st.one_of(
    st.sampled_from(KEYS), st.text(alphabet=string.ascii_letters + "_", min_size=1, max_size=8)
)
docs = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(keys, children, max_size=6)
    ),
    max_leaves=30,
).filter(lambda d: isinstance(d, dict))


# --------------------------------------------------------------------------- valid scenarios
pos = st.floats(min_value=0.0, exclude_min=True, allow_nan=False, allow_infinity=False)
small_pos = st.floats(min_value=1e-3, max_value=1e4, allow_nan=False)
finite = st.floats(allow_nan=False, allow_infinity=False)
any_text = st.text(max_size=20)  # full unicode: quotes, backslashes, control characters
table3x3 = st.lists(st.lists(small_pos, min_size=3, max_size=3), min_size=3, max_size=3)
bool3x3 = st.lists(st.lists(st.booleans(), min_size=3, max_size=3), min_size=3, max_size=3)
PRESETS = ["open", "high-canyon", "low-canyon", "realistic", "helsinki"]
SENSORS = ["gps", "ahrs", "ads", "imu", "vision", "lte", "gps_imu", "ads_imu"]
#: rates and delays that are whole numbers of steps at dt_s = 0.01 and 0.005
RATES = [1.0, 2.0, 4.0, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0]
DELAYS = [0.0, 0.01, 0.05, 0.1, 0.2, 1.0]
STATE_KEYS = ["x_N", "x_E", "h", "V_T", "alpha", "beta", "phi", "theta", "psi", "p", "q", "r"]


def _optional(draw, table: dict, key: str, strategy) -> None:
    if draw(st.booleans()):
        table[key] = draw(strategy)


@st.composite
def city_tables(draw):
    mode = draw(st.sampled_from(["preset", "generator", "loader"]))
    if mode == "preset":
        return {"preset": draw(st.sampled_from(PRESETS))}
    if mode == "generator":
        t = {"generator": draw(st.sampled_from(["open", "canyon", "grid"]))}
        _optional(draw, t, "seed", st.integers(0, 2**31))
        _optional(
            draw,
            t,
            "params",
            st.dictionaries(
                st.sampled_from(["street_width_m", "blocks", "height_m", "name"]),
                st.one_of(small_pos, st.integers(1, 50), any_text, st.booleans()),
                max_size=3,
            ),
        )
        return t
    t = {"loader": draw(st.sampled_from(["geojson", "osm", "nyc"]))}
    t["path"] = draw(st.text(min_size=1, max_size=20))
    _optional(draw, t, "storey_height_m", small_pos)
    _optional(draw, t, "default_height_m", small_pos)
    return t


@st.composite
def guidance_tables(draw):
    t = {"alt_m": draw(pos)}
    _optional(draw, t, "profile", st.sampled_from(["centreline", "sinusoid"]))
    _optional(draw, t, "airspeed_mps", pos)
    _optional(draw, t, "east_m", finite)
    _optional(draw, t, "heading_deg", st.floats(-360, 360))
    _optional(draw, t, "amplitude_m", st.floats(0, 1e4))
    _optional(draw, t, "wavelength_m", pos)
    _optional(draw, t, "start", st.sampled_from(["up", "down"]))
    _optional(draw, t, "rho_bar", pos)
    return t


@st.composite
def sensor_tables(draw):
    t = {"type": draw(st.sampled_from(SENSORS))}
    _optional(draw, t, "rate_hz", st.sampled_from(RATES))
    _optional(draw, t, "delay_s", st.sampled_from(DELAYS))
    _optional(draw, t, "phase_s", st.sampled_from(DELAYS))
    _optional(draw, t, "enabled", st.booleans())
    noise = st.dictionaries(
        st.sampled_from([*STATE_KEYS, "horizontal", "vertical", "phi_deg", "pixel_sigma"]),
        st.one_of(small_pos, table3x3, st.sampled_from(["survey-a", "urban"])),
        max_size=3,
    )
    _optional(draw, t, "noise", noise)
    _optional(draw, t, "filter_noise", noise)
    _optional(
        draw,
        t,
        "availability",
        st.one_of(st.sampled_from(["all", "none", "alt1", "alt12"]), bool3x3),
    )
    if t["type"] == "vision" or draw(st.booleans()):
        t["mount"] = draw(st.sampled_from(["left", "right"]))
    _optional(draw, t, "max_range_m", small_pos)
    _optional(draw, t, "in_intersection", st.sampled_from(["drop", "keep"]))
    return t


@st.composite
def scenario_tables(draw):
    """A scenario the schema accepts (before any mutation)."""
    dt = draw(st.sampled_from([0.01, 0.005]))
    doc = {"city": draw(city_tables()), "guidance": draw(guidance_tables())}
    _optional(draw, doc, "name", any_text)
    _optional(draw, doc, "description", any_text)
    _optional(
        draw,
        doc,
        "sensors",
        st.dictionaries(
            st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_-]{0,7}", fullmatch=True),
            sensor_tables(),
            max_size=4,
        ),
    )
    if draw(st.booleans()):
        f = {}
        _optional(draw, f, "kind", st.sampled_from(["ekf", "enkf"]))
        _optional(draw, f, "particles", st.integers(2, 5000))
        _optional(draw, f, "delay_compensation", st.sampled_from([True, False, "naive"]))
        _optional(draw, f, "process_noise", pos)
        _optional(draw, f, "process_noise_diag", st.lists(small_pos, min_size=12, max_size=12))
        _optional(draw, f, "inflation", st.floats(1.0, 10.0))
        _optional(draw, f, "localization", st.sampled_from(["none", "position"]))
        doc["filter"] = f
    mc = {"dt_s": dt}
    _optional(draw, mc, "runs", st.integers(1, 2**31))
    _optional(draw, mc, "seed", st.integers(0, 2**63 - 1))
    _optional(draw, mc, "chunk_runs", st.integers(1, 1000))
    _optional(draw, mc, "precision", st.sampled_from(["float32", "float64"]))
    mc["duration_s"] = draw(st.integers(1, 4000)) * dt
    doc["montecarlo"] = mc
    if draw(st.booleans()):
        v = {}
        _optional(draw, v, "params", st.just("aerosonde-paper"))
        _optional(draw, v, "truth_process_noise", st.booleans())
        _optional(
            draw,
            v,
            "initial_state",
            st.fixed_dictionaries({"V_T": pos}, optional={k: finite for k in ("x_N", "h", "psi")}),
        )
        _optional(
            draw,
            v,
            "initial_sigma",
            st.dictionaries(st.sampled_from(STATE_KEYS), st.floats(0, 1e3), max_size=4),
        )
        doc["vehicle"] = v
    if draw(st.booleans()):
        doc["output"] = draw(
            st.fixed_dictionaries(
                {},
                optional={
                    "record_every_steps": st.integers(1, 100),
                    "save_truth": st.booleans(),
                    "save_estimate": st.booleans(),
                },
            )
        )
    return doc


def _leaf_paths(node, prefix=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaf_paths(v, (*prefix, k))
    else:
        yield prefix


@st.composite
def scenario_docs(draw):
    """Valid scenarios, half of them then mutated once (see the module doc)."""
    doc = draw(scenario_tables())
    how = draw(st.sampled_from(["none", "none", "none", "drop", "unknown", "leaf"]))
    if how == "drop":
        del doc[draw(st.sampled_from(["city", "guidance"]))]
    elif how == "unknown":
        tables = [()] + [(k,) for k, v in doc.items() if isinstance(v, dict)]
        where = draw(st.sampled_from(tables))
        node = doc
        for k in where:
            node = node[k]
        node["no_such_key_" + draw(st.text(string.ascii_lowercase, max_size=4))] = 1
    elif how == "leaf":
        path = draw(st.sampled_from(sorted(_leaf_paths(doc), key=str)))
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = draw(scalars)
    return doc


FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_loader_never_raises_uncaught():
    seen = Counter()

    @FUZZ
    @given(st.one_of(docs, scenario_docs()))
    def check(doc):
        try:
            s = scenario_from_dict(doc)
        except InputError as err:
            seen["invalid"] += 1
            event("invalid")
            line = err.one_line()
            assert line.startswith("error:") and "\n" not in line
        else:
            seen["valid"] += 1
            event("valid")
            assert s.montecarlo.runs >= 1
            assert s.city is not None and s.guidance.alt_m > 0

    check()
    total = seen["valid"] + seen["invalid"]
    print(f"loader fuzz: {seen['valid']}/{total} valid")
    assert seen["valid"] >= 0.2 * total, seen  # both branches really run
    assert seen["invalid"] >= 0.2 * total, seen


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(lambda t: t.encode("utf-8", "replace")))
def test_raw_bytes_never_raise_uncaught(data):
    import tempfile
    from pathlib import Path

    from urbannav.config import load_scenario

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.toml"
        f.write_bytes(data)
        try:
            load_scenario(f)
        except InputError as err:
            assert "\n" not in err.one_line()


def test_dumps_then_load_is_equal_when_valid():
    seen = Counter()

    @FUZZ
    @given(scenario_docs())
    def check(doc):
        seen["total"] += 1
        try:
            s = scenario_from_dict(doc)
        except InputError:
            event("invalid")
            return
        seen["valid"] += 1
        event("valid")
        text = dump_scenario(s)
        back = scenario_from_dict(tomllib.loads(text))
        assert back == s
        assert dump_scenario(back) == text  # the dump is a fixed point

    check()
    print(f"round trip: {seen['valid']}/{seen['total']} valid")
    assert seen["valid"] >= 0.3 * seen["total"], seen  # the property really ran


def test_dumps_toml_writes_what_tomllib_reads():
    data = {"a": {"b": 1, "c": [1.5, "x"], "d": {"e": True}}, "top": 'q"\\'}
    assert tomllib.loads(dumps_toml(data)) == data
