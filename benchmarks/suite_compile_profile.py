"""Where the test suite's time goes: per test, its wall time and JAX's compile events.

A pytest plugin (load it with ``-p``; the folder must be on ``PYTHONPATH``) that listens to
``jax.monitoring``'s duration events (tracing ``jaxpr_trace_duration``, lowering
``jaxpr_to_mlir_module_duration``, XLA ``backend_compile_duration``, and the persistent cache's
``cache_retrieval_time_sec`` and ``compile_time_saved_sec``) and writes one JSON line per test
(setup, call and teardown together, so a module fixture counts in its first test) to
``$SUITE_PROFILE_DIR/<xdist worker>.jsonl``. Compiles in subprocesses (the CLI tests, Dask
workers) are not seen: they show as wall time without compile. Then summarise::

    SUITE_PROFILE_DIR=/tmp/sprof PYTHONPATH=benchmarks python -m pytest -q \\
        -p suite_compile_profile
    python benchmarks/suite_compile_profile.py /tmp/sprof [--top 30]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import time
from pathlib import Path

import pytest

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

    def listen(self, event: str, duration_secs: float, **_kw) -> None:
        if event in EVENTS:
            self.acc[EVENTS[event]] += duration_secs

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        if self.out is None:
            self.folder.mkdir(parents=True, exist_ok=True)
            worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
            self.out = open(self.folder / f"{worker}.jsonl", "a")  # noqa: SIM115
        before = collections.Counter(self.acc)
        t0 = time.perf_counter()
        yield
        row = {"id": item.nodeid, "wall": time.perf_counter() - t0}
        row.update({k: v - before[k] for k, v in self.acc.items() if v - before[k] > 0})
        self.out.write(json.dumps(row) + "\n")
        self.out.flush()


def pytest_configure(config):
    import jax.monitoring

    rec = _Recorder(Path(os.environ.get("SUITE_PROFILE_DIR", "suite-profile")))
    jax.monitoring.register_event_duration_secs_listener(rec.listen)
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path)
    ap.add_argument("--top", type=int, default=30)
    a = ap.parse_args()
    summarise(a.folder, a.top)


if __name__ == "__main__":
    main()
