"""Tasks of a study: one point x one chunk of runs, computed wherever an executor puts them.

A task is a plain dict (picklable, small): the point's resolved scenario as TOML text, the
folder its relative paths refer to, the run range and whether JAX runs in 64-bit (the submitting
process's mode, or on where the point's ``montecarlo.precision`` is float64). Run ``i`` of a
point uses the key ``fold_in(PRNGKey(seed), i)`` in micro-batches of fixed shape
(:func:`urbannav.sim.montecarlo.compute_runs`), so a task's arrays are the same in this process
or on any Dask worker, and whatever the chunking.
"""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np

from urbannav.config import scenario_from_dict
from urbannav.digest import text_digest
from urbannav.precision import exact_x64
from urbannav.sensors.schedule import Capacity
from urbannav.sim.closed_loop import diagnostic_names
from urbannav.sim.montecarlo import compute_runs
from urbannav.sim.runners import RunnerCache
from urbannav.sim.setup import build_city, build_model

#: Record fields a study keeps per run (the sensor-indexed ones differ between points).
RUN_FIELDS = ("truth", "estimate", "std", "nees", "alt_class", "sl_class")
#: What a point study (``urbannav run``) keeps besides (``sweeps.store.POINT_FIELDS``).
POINT_FIELDS = (
    "available",
    "nis_sum",
    "nis_count",
    "wind_truth",
    "wind_estimate",
    "wind_std",
    "gate_tested",
    "gate_rejected",
    "aux_estimate",
    "aux_std",
    "sensor_truth",
)


def gated_sensors(scenario) -> list[str]:
    """The enabled sensors of ``scenario`` with an innovation gate (``gate_sigma`` or
    ``gate_probability`` set), by name. A sweep keeps their counts per sensor as
    ``<sensor>_gate_tested`` and ``<sensor>_gate_rejected`` (axes, run, time), the gate
    counts of the closed loop's record (``sim.closed_loop.Record``: acquisitions tested and
    rejected from the start to each record); a point study keeps the record's
    ``gate_tested`` / ``gate_rejected`` with their ``sensor`` axis instead."""
    return [
        name
        for name, sec in scenario.sensors.items()
        if sec.enabled and (sec.gate_sigma is not None or sec.gate_probability is not None)
    ]


def task_key(fingerprint: str, index: tuple[int, ...], start: int) -> str:
    """A stable, unique name of a task (Dask key, log entry)."""
    return f"urbannav-{fingerprint[:12]}-" + "-".join(str(i) for i in index) + f"-r{start}"


def make_payload(
    scenario_toml: str,
    base_dir: str,
    start: int,
    stop: int,
    x64: bool,
    capacity: dict[str, tuple[int, int]] | None = None,
    pad: dict[str, list[int]] | None = None,
    full: bool = False,
) -> dict:
    """What a worker needs for one task. ``capacity``: per sensor, the study's delay-line
    entries and clone slots (:func:`urbannav.sim.setup.study_capacity`), so that points that
    differ only in rates, phases and delays run one compiled program. ``pad``: array shapes to
    pad the point's city to (:func:`urbannav.city.pad.pad_to`), so that points of one
    structure in different cities share one compiled program (masked: results unchanged).
    ``full``: return the whole record of each run (a point study, ``urbannav run``: also
    ``POINT_FIELDS``, the sensors' availability and NIS and the wind)."""
    out = {
        "scenario_toml": scenario_toml,
        "base_dir": base_dir,
        "start": int(start),
        "stop": int(stop),
        "x64": bool(x64),
        "capacity": {k: [int(v[0]), int(v[1])] for k, v in (capacity or {}).items()},
    }
    if pad:
        out["pad"] = {k: [int(x) for x in v] for k, v in pad.items()}
    if full:
        out["full"] = True
    return out


class TaskCache:
    """Built models and compiled closed loops of one process, reused across its tasks."""

    def __init__(self) -> None:
        self.models: dict[str, Any] = {}
        self.runners: dict[bool, RunnerCache] = {}

    def model(
        self,
        toml_text: str,
        base_dir: str,
        x64: bool,
        capacity: dict | None = None,
        pad: dict | None = None,
    ):
        cap = {k: Capacity(*v) for k, v in sorted((capacity or {}).items())}
        key = self._key(toml_text, base_dir, x64, capacity, pad)
        if key not in self.models:
            s = scenario_from_dict(tomllib.loads(toml_text))
            city = build_city(s, base_dir)
            self.models[key] = build_model(s, city=city, capacity=cap or None, pad=pad)
        return self.models[key]

    @staticmethod
    def _key(toml_text, base_dir, x64, capacity, pad) -> str:
        cap = {k: Capacity(*v) for k, v in sorted((capacity or {}).items())}
        pad_text = "" if not pad else repr(sorted((k, tuple(v)) for k, v in pad.items()))
        key = f"{x64}|{base_dir}|{cap}|{pad_text}|{toml_text}"
        return text_digest(key)

    def put(self, model, payload: dict) -> None:
        """Use ``model`` (built already for ``payload``'s scenario, e.g. a prebuilt one given
        to :func:`urbannav.sweeps.point.run_study`) for the tasks of that scenario."""
        key = self._key(
            payload["scenario_toml"],
            payload["base_dir"],
            payload["x64"],
            payload.get("capacity"),
            payload.get("pad"),
        )
        self.models[key] = model

    def model_of(self, payload: dict):
        """The built model of ``payload``'s scenario (cached)."""
        return self.model(
            payload["scenario_toml"],
            payload["base_dir"],
            payload["x64"],
            payload.get("capacity"),
            payload.get("pad"),
        )

    def runner(self, model, x64: bool):
        return self.runners.setdefault(x64, RunnerCache()).get(model)


def compute_task(payload: dict, cache: TaskCache | None = None) -> dict[str, np.ndarray]:
    """Runs ``start..stop-1`` of the payload's scenario: ``RUN_FIELDS`` arrays, leading axis
    ``stop - start``."""
    cache = cache if cache is not None else TaskCache()
    # the payload's 64-bit mode, in this thread only (the process's own setting is left alone)
    with exact_x64(payload["x64"]):
        model = cache.model(
            payload["scenario_toml"],
            payload["base_dir"],
            payload["x64"],
            payload.get("capacity"),
            payload.get("pad"),
        )
        runner = cache.runner(model, payload["x64"])
        seed = model.scenario.montecarlo.seed
        rec = compute_runs(runner, model, seed, payload["start"], payload["stop"])
    out = {k: rec[k] for k in RUN_FIELDS}
    if payload.get("full"):  # a point study keeps the whole record (store.POINT_FIELDS)
        for k in POINT_FIELDS:
            if k in rec:
                out[k] = rec[k]
    if "diag" in rec:  # the sensors' per-step diagnostics (GNSS): one array per name
        for c, (sensor, name) in enumerate(diagnostic_names(model)):
            out[f"{sensor}_{name}"] = rec["diag"][:, :, c]
    if not payload.get("full") and "gate_tested" in rec:  # a sweep: the gates' counts by name
        order = [inst.name for inst in model.suite]
        for name in gated_sensors(model.scenario):
            c = order.index(name)
            out[f"{name}_gate_tested"] = rec["gate_tested"][:, :, c]
            out[f"{name}_gate_rejected"] = rec["gate_rejected"][:, :, c]
    return out


def dask_task(payload: dict) -> dict[str, np.ndarray]:
    """:func:`compute_task` on a Dask worker, with a cache kept on the worker object."""
    from distributed import get_worker  # deferred: distributed

    w = get_worker()
    cache = getattr(w, "_urbannav_task_cache", None)
    if cache is None:
        cache = TaskCache()
        w._urbannav_task_cache = cache
    return compute_task(payload, cache)
