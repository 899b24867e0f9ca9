"""Property-based fuzzing of the loader: generated TOML never raises anything but InputError."""

import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from urbannav.config import dumps_toml, scenario_from_dict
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


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(docs)
def test_loader_never_raises_uncaught(doc):
    try:
        s = scenario_from_dict(doc)
    except InputError as err:
        line = err.one_line()
        assert line.startswith("error:") and "\n" not in line
    else:
        assert s.montecarlo.runs >= 1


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


@settings(max_examples=200, deadline=None)
@given(docs)
def test_dumps_then_load_is_equal_when_valid(doc):
    try:
        s = scenario_from_dict(doc)
    except InputError:
        return
    import tomllib

    from urbannav.config import dump_scenario

    assert scenario_from_dict(tomllib.loads(dump_scenario(s))) == s
    assert isinstance(dumps_toml({"a": {"b": 1}}), str)
