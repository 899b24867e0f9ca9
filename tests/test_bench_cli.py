"""``urbannav bench --json`` at a tiny size (issue 18, item 5): every figure is there, positive
and consistent with the sizes asked for. Throughput itself is not judged (shared CPUs)."""

import contextlib
import io
import json
import math

import pytest

from urbannav.cli.main import main

PARTICLES, STEPS = 4, 4


def _have_peers() -> bool:
    try:
        import filterpy  # noqa: F401
        import stonesoup  # noqa: F401
    except ImportError:  # the peers are the optional `bench` extra
        return False
    return True


PEERS = _have_peers()


@pytest.fixture(scope="module")
def bench():
    argv = ["bench", "--json", f"--particles={PARTICLES}", f"--steps={STEPS}", "--reps=1"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            main(argv if PEERS else [*argv, "--no-peers"])
        except SystemExit as ex:
            assert ex.code in (0, None), ex.code
    return json.loads(buf.getvalue())


def _positive(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def test_bench_json_has_every_figure(bench):
    for k in ("backend", "device", "machine", "jax"):
        assert isinstance(bench[k], str) and bench[k], k
    for k in ("ours_enkf_particle_steps_per_s", "ours_ekf_run_steps_per_s"):
        assert _positive(bench[k]), (k, bench.get(k))
    assert _positive(bench["ours_ins_run_steps_per_s"])
    ratio = bench["ours_ins_run_steps_per_s"] / bench["ours_ekf_run_steps_per_s"]
    assert bench["ratio_ins_ekf"] == pytest.approx(ratio, rel=1e-12)
    same = bench["ours_ins_run_steps_per_s"] / bench["ekf_with_imu"]["run_steps_per_s"]
    assert bench["ratio_ins_ekf_same_truth"] == pytest.approx(same, rel=1e-12)
    peer_keys = (
        "filterpy_particle_steps_per_s",
        "stonesoup_particle_steps_per_s",
        "ratio_filterpy",
        "ratio_stonesoup",
    )
    if PEERS:
        assert bench["peers_model"] == "numpy"
        for k in peer_keys:
            assert _positive(bench[k]), (k, bench.get(k))
    else:
        assert not any(k in bench for k in peer_keys)


@pytest.mark.parametrize("kind", ["enkf", "ekf", "ins"])
def test_bench_json_follows_the_sizes_asked_for(bench, kind):
    b = bench[kind]
    assert b["steps"] == STEPS and b["dtype"] == "float32"
    assert b["particles"] == (PARTICLES if kind == "enkf" else 0)
    assert b["runs"] > 0 and b["runs"] % 8 == 0  # whole micro-batches
    assert len(b["times_s"]) == 1 and all(_positive(t) for t in b["times_s"])
    assert _positive(b["compile_and_first_call_s"])
    # the figure is the work done over the median timed call
    rs = b["runs"] * b["steps"] / b["times_s"][0]
    assert b["run_steps_per_s"] == pytest.approx(rs, rel=1e-9)
    per = PARTICLES if kind == "enkf" else 1
    assert b["particle_steps_per_s"] == pytest.approx(rs * per, rel=1e-9)
    key = "ours_enkf_particle_steps_per_s" if kind == "enkf" else f"ours_{kind}_run_steps_per_s"
    assert bench[key] == b["particle_steps_per_s" if kind == "enkf" else "run_steps_per_s"]


@pytest.mark.skipif(not PEERS, reason="FilterPy and Stone Soup (the bench extra) not installed")
def test_bench_ratios_are_ours_over_the_peers(bench):
    ours = bench["ours_enkf_particle_steps_per_s"]
    assert bench["ratio_filterpy"] == pytest.approx(ours / bench["filterpy_particle_steps_per_s"])
    assert bench["ratio_stonesoup"] == pytest.approx(ours / bench["stonesoup_particle_steps_per_s"])
