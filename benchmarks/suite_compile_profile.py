"""Where the test suite's time goes: per test, its wall time and JAX's compile events.

A pytest plugin (load it with ``-p``; the folder must be on ``PYTHONPATH``) that listens to
``jax.monitoring``'s duration events (tracing ``jaxpr_trace_duration``, lowering
``jaxpr_to_mlir_module_duration``, XLA ``backend_compile_duration``, and the persistent cache's
``cache_retrieval_time_sec`` and ``compile_time_saved_sec``) and writes one JSON line per test
(setup, call and teardown together, so a module fixture counts in its first test) to
``$SUITE_PROFILE_DIR/<xdist worker>.jsonl``. A row also lists the test's XLA compiles of at
least :data:`PROGRAM_MIN_S` by JAX's program name (``programs``) and the closed loops it built
(``loops``: a digest of :func:`urbannav.sim.runners.structure_key` and a short label; recorded
by wrapping ``urbannav.sim.closed_loop.make_run``). Compiles in subprocesses (the CLI tests,
Dask workers) are not seen: they show as wall time without compile. Then summarise (per file,
then the census of programs and of closed-loop structures)::

    SUITE_PROFILE_DIR=/tmp/sprof PYTHONPATH=benchmarks python -m pytest -q \\
        -p suite_compile_profile
    python benchmarks/suite_compile_profile.py /tmp/sprof [--top 30]
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import time
from pathlib import Path

import pytest

#: XLA compiles at least this long are listed one by one (``programs``: fun_name, seconds)
PROGRAM_MIN_S = 0.5

EVENTS = {
    "/jax/core/compile/backend_compile_duration": "compile",
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/compilation_cache/cache_retrieval_time_sec": "cache_read",
    "/jax/compilation_cache/compile_time_saved_sec": "cache_saved",
}


class _Recorder:
    def __init__(self, folder: Path):
        self.acc: collections.Counter = collections.Counter()
        self.folder = folder
        self.out = None
        self.programs: list = []
        self.loops: list = []

    def listen(self, event: str, duration_secs: float, **kw) -> None:
        if event in EVENTS:
            self.acc[EVENTS[event]] += duration_secs
            if EVENTS[event] == "compile" and duration_secs >= PROGRAM_MIN_S:
                self.programs.append([kw.get("fun_name", "?"), round(duration_secs, 2)])

    def built(self, model) -> None:
        """A closed loop was built (traced next): its structure's digest and a short label."""
        from urbannav.sim.runners import structure_key

        key = hashlib.sha1(repr(structure_key(model)).encode()).hexdigest()[:10]
        suite = "+".join(i.name for i in model.suite)
        label = f"{model.filt.kind} {suite} n={model.n_steps}/{model.record_every}"
        self.loops.append([key, label])

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        if self.out is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
            self.out = open(self.folder / f"{worker}.jsonl", "a")  # noqa: SIM115
        before = collections.Counter(self.acc)
        self.programs, self.loops = [], []
        t0 = time.perf_counter()
        yield
        row = {"id": item.nodeid, "wall": time.perf_counter() - t0}
        row.update({k: v - before[k] for k, v in self.acc.items() if v - before[k] > 0})
        if self.programs:
            row["programs"] = self.programs
        if self.loops:
            row["loops"] = self.loops
        self.out.write(json.dumps(row) + "\n")
        self.out.flush()


def pytest_configure(config):
    import jax.monitoring

    rec = _Recorder(Path(os.environ.get("SUITE_PROFILE_DIR", "suite-profile")))
    jax.monitoring.register_event_duration_secs_listener(rec.listen)
    from urbannav.sim import closed_loop

    make_run = closed_loop.make_run

    def recorded_make_run(model, *args, **kwargs):
        rec.built(model)
        return make_run(model, *args, **kwargs)

    closed_loop.make_run = recorded_make_run
    config.pluginmanager.register(rec, "suite_compile_profile_recorder")


def summarise(folder: Path, top: int) -> None:
    rows = [json.loads(line) for f in sorted(folder.glob("*.jsonl")) for line in f.open()]
    if not rows:
        raise SystemExit(f"{folder}: no *.jsonl rows (run pytest with -p suite_compile_profile)")
    keys = ("wall", "compile", "trace", "lower", "cache_read", "cache_saved")
    tot = {k: sum(r.get(k, 0.0) for r in rows) for k in keys}
    print(f"{len(rows)} tests; summed over the workers:")
    for k in keys:
        print(f"  {k:11s} {tot[k]:8.1f} s  ({tot[k] / tot['wall']:5.1%} of the tests' wall)")
    per: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in rows:
        f = r["id"].split("::")[0]
        per[f]["n"] += 1
        for k in keys:
            per[f][k] += r.get(k, 0.0)
    print(f"\nthe {top} files with the most wall time (s):")
    print(f"{'wall':>7s} {'compile':>7s} {'trace+lower':>11s} {'tests':>5s}  file")
    for f, c in sorted(per.items(), key=lambda kv: -kv[1]["wall"])[:top]:
        print(
            f"{c['wall']:7.1f} {c['compile']:7.1f} {c['trace'] + c['lower']:11.1f} {c['n']:5d}  {f}"
        )


def census(folder: Path, top: int) -> None:
    """The XLA compiles by program name, and the closed loops built by structure."""
    rows = [json.loads(line) for f in sorted(folder.glob("*.jsonl")) for line in f.open()]
    n: collections.Counter = collections.Counter()
    secs: collections.Counter = collections.Counter()
    for r in rows:
        for name, s in r.get("programs", []):
            n[name] += 1
            secs[name] += s
    print(
        f"\nXLA compiles of at least {PROGRAM_MIN_S} s: {sum(n.values())}, {sum(secs.values()):.1f} s"
    )
    for name, s in secs.most_common(top):
        print(f"  {s:8.1f} s {n[name]:4d}x  {name}")
    loops: dict[str, list] = collections.defaultdict(list)
    for r in rows:
        for key, label in r.get("loops", []):
            loops[key].append((r["id"].split("::")[0], label))
    builds = sum(len(v) for v in loops.values())
    print(f"\nclosed loops built (traced): {builds}, distinct structures: {len(loops)}")
    for _key, v in sorted(loops.items(), key=lambda kv: -len(kv[1]))[:top]:
        files = sorted({f.removeprefix("tests/") for f, _ in v})
        print(
            f"  {len(v):3d}x  {v[0][1]}  ({', '.join(files[:3])}{' ...' if len(files) > 3 else ''})"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path)
    ap.add_argument("--top", type=int, default=30)
    a = ap.parse_args()
    summarise(a.folder, a.top)
    census(a.folder, a.top)


if __name__ == "__main__":
    main()
