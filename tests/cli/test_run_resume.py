"""``urbannav run --resume`` through the command line (issue 18, item 4): after an interrupted
run it finishes with the arrays of an uninterrupted one; another scenario, seed or run count is
refused (exit 2, one line); a damaged or misplaced chunk file is computed again, never mixed in.

The interrupt: the chunk writer fails (disk full) after the first chunks are on disk. The
commands run in this process (``urbannav.cli.main.main``); their closed loops share one compiled
program through a module-wide runner cache.
"""

from pathlib import Path

import numpy as np
import pytest

from urbannav.cli.main import main
from urbannav.results.store import read_result
from urbannav.sim import montecarlo
from urbannav.sim.api import partial_dir_for
from urbannav.sim.runners import RunnerCache

TEST1 = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "test1.toml"
#: 24 runs of 1 s in 3 chunks of 8
ARGS = ["--runs", "24", "--set", "montecarlo.duration_s=1", "--set", "montecarlo.chunk_runs=8"]
VARS = ("truth", "estimate", "std", "nees", "nis_count", "rms_final")
_CACHE = RunnerCache()


@pytest.fixture(scope="module", autouse=True)
def shared_program():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(montecarlo, "make_chunk_runner", _CACHE.get)
        yield


def _run(out: Path, *extra: str) -> int:
    try:
        main(["run", str(TEST1), "-o", str(out), *ARGS, *extra])
    except SystemExit as ex:
        return int(ex.code or 0)
    return 0


def _error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith(("error:", "internal error:"))]


@pytest.fixture(scope="module")
def reference(shared_program, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "r"
    assert _run(out) == 0
    return read_result(out)


def _interrupt(monkeypatch, capsys, out: Path, saved: int) -> Path:
    """Run into ``out`` with the chunk writer failing once ``saved`` chunks are written."""
    real = montecarlo._save_chunk
    calls = []

    def failing(path, rec, meta=None):
        calls.append(path)
        if len(calls) > saved:
            raise OSError(28, "No space left on device")
        real(path, rec, meta)

    monkeypatch.setattr(montecarlo, "_save_chunk", failing)
    assert _run(out) == 1
    monkeypatch.setattr(montecarlo, "_save_chunk", real)
    err = capsys.readouterr().err
    assert "No space left on device" in err
    pdir = partial_dir_for(out)
    assert not out.exists()
    assert sorted(p.name for p in pdir.glob("chunk_*.npz")) == [
        f"chunk_{i:05d}.npz" for i in range(saved)
    ]
    return pdir


def _same(ds, ref):
    for v in VARS:
        np.testing.assert_array_equal(ds[v].values, ref[v].values, err_msg=v)


def test_resume_after_an_interrupt_equals_the_uninterrupted_run(
    tmp_path, monkeypatch, capsys, reference
):
    out = tmp_path / "r"
    pdir = _interrupt(monkeypatch, capsys, out, saved=1)
    assert _run(out) == 2  # without --resume: refused
    lines = _error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "--resume" in lines[0]
    assert _run(out, "--resume") == 0
    capsys.readouterr()
    _same(read_result(out), reference)
    assert not pdir.exists()


@pytest.mark.parametrize(
    "change",
    [
        ["--seed", "7"],
        ["--set", "filter.process_noise=2e-4"],
        ["--set", "sensors.gps.enabled=false"],
        ["--runs", "32"],
        ["--set", "montecarlo.precision=float64"],
    ],
    ids=["seed", "filter", "sensors", "runs", "precision"],
)
def test_resume_with_another_scenario_or_seed_is_refused(tmp_path, monkeypatch, capsys, change):
    out = tmp_path / "r"
    pdir = _interrupt(monkeypatch, capsys, out, saved=1)
    before = {p.name: p.read_bytes() for p in pdir.iterdir()}
    assert _run(out, "--resume", *change) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err  # one line, nothing else
    assert err.startswith("error: --resume:") and "another scenario" in err
    assert not out.exists()
    assert {p.name: p.read_bytes() for p in pdir.iterdir()} == before  # left as it was


def test_resume_with_an_unreadable_record_is_refused(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r"
    pdir = _interrupt(monkeypatch, capsys, out, saved=1)
    (pdir / "partial.json").write_text("{not json")
    assert _run(out, "--resume") == 2
    assert capsys.readouterr().err.startswith("error: --resume:")


def test_damaged_or_misplaced_chunks_are_computed_again(tmp_path, monkeypatch, capsys, reference):
    out = tmp_path / "r"
    pdir = _interrupt(monkeypatch, capsys, out, saved=2)
    c0, c1 = pdir / "chunk_00000.npz", pdir / "chunk_00001.npz"
    good0 = c0.read_bytes()
    damaged = bytearray(good0)
    mid = len(damaged) // 2
    damaged[mid : mid + 64] = bytes(64)  # zeros over part of an array: the zip CRC fails
    c0.write_bytes(bytes(damaged))
    c1.write_bytes(good0)  # a valid chunk file, but of runs 0..7, in the place of 8..15
    assert _run(out, "--resume") == 0
    err = capsys.readouterr().err
    assert "chunk_00000.npz: unreadable" in err and "runs 0..7 again" in err
    assert "chunk_00001.npz: holds runs 0..7, not 8..15" in err and "runs 8..15 again" in err
    _same(read_result(out), reference)


def test_a_chunk_with_altered_arrays_is_computed_again(tmp_path, monkeypatch, capsys, reference):
    """A readable chunk whose arrays were changed (rewritten with valid zip checksums) is
    caught by its digest."""
    out = tmp_path / "r"
    pdir = _interrupt(monkeypatch, capsys, out, saved=1)
    c0 = pdir / "chunk_00000.npz"
    with np.load(c0) as z:
        rec = {k: z[k] for k in z.files}
    rec["estimate"] = rec["estimate"] + np.float32(0.5)
    np.savez(c0, **rec)
    assert _run(out, "--resume") == 0
    assert "do not match their digest" in capsys.readouterr().err
    _same(read_result(out), reference)
