"""The study's single result: ``DIR/result.zarr`` written task by task, plus a task log.

Layout of ``DIR``:

* ``result.zarr``: one xarray Dataset (Zarr format 2). Dimensions: the study axes (in order),
  then ``run``, ``time``, ``state``. Per-run variables ``truth``, ``estimate``, ``std``
  ``(*axes, run, time, state)``, ``nees``, ``alt_class``, ``sl_class`` ``(*axes, run, time)``;
  NaN / -1 where a task has not (yet) written. Zarr chunks are one point x one task's runs, so
  every task owns its chunks and writing a task twice writes the same bytes twice. After the
  last task, metrics per point: ``rms_error (*axes, time, state)``, ``rms_final (*axes,
  state)``, ``rms_horizontal_final (*axes)`` (``sqrt(rms_N^2 + rms_E^2)``), ``sigma_rms``,
  ``sigma_final``, ``nees_mean (*axes, time)``, ``nees_time_mean (*axes)``.
* ``tasks.jsonl``: one line per finished task (appended after its chunks are written);
  ``--resume`` skips the tasks listed there.
* ``errors.log``: the point, task and traceback of every task that raised.
* ``study.toml``: the study file as given; ``manifest.json``: axes, fingerprint, progress.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from urbannav.errors import InputError
from urbannav.results import metrics
from urbannav.states import STATE_NAMES
from urbannav.sweeps.study import Study
from urbannav.sweeps.tasks import RUN_FIELDS

ZARR_NAME = "result.zarr"
TASKS_LOG = "tasks.jsonl"
ERRORS_LOG = "errors.log"
MANIFEST_NAME = "manifest.json"
STUDY_COPY = "study.toml"

_INT_FIELDS = ("alt_class", "sl_class")
_STATE_FIELDS = ("truth", "estimate", "std")


def _run_dims(study: Study, name: str) -> list[str]:
    """Dimensions of a per-run variable: the axes, ``run``, ``time`` (and ``state``)."""
    return (
        [a.name for a in study.axes]
        + ["run", "time"]
        + (["state"] if name in _STATE_FIELDS else [])
    )


def diag_fields(study: Study) -> tuple[str, ...]:
    """``<sensor>_<name>`` of the sensors' per-step diagnostics (e.g. GNSS satellites, HDOP)
    over every point, in order of appearance (a point without one keeps its fill, NaN)."""
    from urbannav.sensors.models import diagnostic_names
    from urbannav.sim.model import build_suite

    out: list[str] = []
    for p in study.points:
        for inst in build_suite(p.scenario):
            for n in diagnostic_names(inst):
                if f"{inst.name}_{n}" not in out:
                    out.append(f"{inst.name}_{n}")
    return tuple(out)


def fingerprint(study: Study) -> str:
    """Hash of everything that determines the arrays (points' scenarios, axes, micro-batch)."""
    from urbannav.sim.montecarlo import MICRO_BATCH

    text = study.fingerprint_text() + f"\n#micro={MICRO_BATCH}"
    return hashlib.sha256(text.encode()).hexdigest()


def tasks_of(study: Study) -> list[tuple[int, int, int]]:
    """``(point number, start, stop)`` of every task, points in order, runs in chunks."""
    from urbannav.sim.montecarlo import chunk_bounds

    return [
        (pi, a, b)
        for pi in range(len(study.points))
        for a, b in chunk_bounds(study.runs, study.chunk_runs)
    ]


def _coords(study: Study, n_time: int, dt_rec_s: float) -> dict[str, Any]:
    coords: dict[str, Any] = {}
    for a in study.axes:
        coords[a.name] = np.asarray(a.coord_labels())
        if a.labels is not None or a.paths is not None:
            for j, p in enumerate(a.field_paths):
                vals = [row[j] for row in a.rows()]
                coords[f"{a.name}__{p.replace('.', '_')}"] = (a.name, np.asarray(vals))
    coords["run"] = np.arange(study.runs)
    coords["time"] = np.arange(n_time) * dt_rec_s
    coords["state"] = list(STATE_NAMES)
    return coords


def create(out: Path, study: Study, study_text: str, fp: str) -> None:
    """A new study folder with an empty (fill-valued) store and a manifest."""
    import dask.array as da

    s0 = study.points[0].scenario
    n_time = s0.n_steps // s0.output.record_every_steps + 1
    dt_rec = s0.output.record_every_steps * s0.montecarlo.dt_s
    shape_ax = list(study.shape)
    cr = min(study.chunk_runs, study.runs)
    data = {}
    for name in RUN_FIELDS:
        three = name in _STATE_FIELDS
        dims = _run_dims(study, name)
        shape = [*shape_ax, study.runs, n_time, *([len(STATE_NAMES)] if three else [])]
        chunks = [1] * len(shape_ax) + [cr, n_time] + ([len(STATE_NAMES)] if three else [])
        if name in _INT_FIELDS:
            arr = da.full(shape, -1, dtype=np.int8, chunks=chunks)
        else:
            arr = da.full(shape, np.nan, dtype=np.float64, chunks=chunks)
        data[name] = (dims, arr)
    for name in diag_fields(study):
        shape = [*shape_ax, study.runs, n_time]
        chunks = [1] * len(shape_ax) + [cr, n_time]
        data[name] = (_run_dims(study, name), da.full(shape, np.nan, np.float64, chunks=chunks))
    ds = xr.Dataset(data, coords=_coords(study, n_time, dt_rec))
    ds.attrs = {
        "kind": "urbannav.sweep",
        "study_name": study.spec.name,
        "study_toml": study_text,
        "fingerprint": fp,
        "axes": json.dumps([a.name for a in study.axes]),
        "seed": int(study.seed),
    }
    from urbannav.results.store import provenance

    ds.attrs.update(provenance())
    out.mkdir(parents=True)
    (out / STUDY_COPY).write_text(study_text)
    ds.to_zarr(out / ZARR_NAME, mode="w", compute=False, consolidated=False, zarr_format=2)
    write_manifest(out, study, fp, complete=False)


def write_manifest(out: Path, study: Study, fp: str, *, complete: bool, **extra: Any) -> None:
    man = {
        "kind": "urbannav.sweep",
        "study": study.spec.name,
        "fingerprint": fp,
        "axes": {a.name: [str(v) for v in a.coord_labels()] for a in study.axes},
        "points": len(study.points),
        "runs": study.runs,
        "chunk_runs": study.chunk_runs,
        "tasks_total": len(tasks_of(study)),
        "complete": complete,
        "files": [ZARR_NAME, TASKS_LOG, MANIFEST_NAME, STUDY_COPY],
        **extra,
    }
    tmp = out / (MANIFEST_NAME + ".tmp")
    tmp.write_text(json.dumps(man, indent=2, sort_keys=True, default=str))
    tmp.replace(out / MANIFEST_NAME)


def read_manifest(out: Path) -> dict[str, Any]:
    p = out / MANIFEST_NAME
    if not p.is_file():
        raise InputError("not a study folder (no manifest.json)", field="-o", value=str(out))
    return json.loads(p.read_text())


def done_tasks(out: Path) -> dict[tuple[int, int], dict[str, Any]]:
    """``(point, start) -> log entry`` of the tasks recorded in ``tasks.jsonl``."""
    p = out / TASKS_LOG
    done: dict[tuple[int, int], dict[str, Any]] = {}
    if not p.exists():
        return done
    for line in p.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError:  # a line cut by a kill: that task runs again
            continue
        done[(int(e["point"]), int(e["start"]))] = e
    return done


def task_log_entries(out: str | Path) -> list[dict[str, Any]]:
    """Every line of ``tasks.jsonl`` (a task listed twice would show here twice)."""
    p = Path(out) / TASKS_LOG
    if not p.exists():
        return []
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()]


def write_task(
    out: Path,
    study: Study,
    point: int,
    start: int,
    stop: int,
    rec: dict[str, np.ndarray],
    info: dict[str, Any],
) -> None:
    """Write one task's runs into its region, then append it to the task log."""
    idx = study.points[point].index
    region: dict[str, slice] = {
        a.name: slice(i, i + 1) for a, i in zip(study.axes, idx, strict=True)
    }
    region["run"] = slice(start, stop)
    data = {}
    for name in (*RUN_FIELDS, *(k for k in rec if k not in RUN_FIELDS)):
        dims = _run_dims(study, name)
        arr = np.asarray(rec[name])
        arr = arr.astype(np.int8) if name in _INT_FIELDS else arr.astype(np.float64)
        data[name] = (dims, arr.reshape((1,) * len(idx) + arr.shape))
    xr.Dataset(data).to_zarr(out / ZARR_NAME, region=region, consolidated=False, zarr_format=2)
    entry = {
        "point": point,
        "start": start,
        "stop": stop,
        "index": list(idx),
        "labels": {k: str(v) for k, v in study.points[point].labels.items()},
        "time": time.time(),
        **info,
    }
    with open(out / TASKS_LOG, "a") as f:
        f.write(json.dumps(entry, default=str) + "\n")
        f.flush()


def log_error(out: Path, study: Study, point: int, start: int, stop: int, text: str) -> None:
    with open(out / ERRORS_LOG, "a") as f:
        p = study.points[point]
        f.write(f"=== point {point} ({p.describe()}), runs {start}..{stop - 1}\n{text}\n")


def finalize(out: Path, study: Study) -> xr.Dataset:
    """Compute the per-point metrics from the stored runs and add them to the store."""
    ds = xr.open_zarr(out / ZARR_NAME, consolidated=False, zarr_format=2)
    truth = ds["truth"].values
    est = ds["estimate"].values
    std = ds["std"].values
    nees = ds["nees"].values
    run_ax = len(study.axes)
    err = metrics.estimation_error(truth, est)
    rms = np.sqrt(np.mean(np.square(err), axis=run_ax))
    sig = np.sqrt(np.mean(np.square(std), axis=run_ax))
    nees_m = np.mean(nees, axis=run_ax)
    ax = [a.name for a in study.axes]
    iN, iE = STATE_NAMES.index("x_N"), STATE_NAMES.index("x_E")
    mets = xr.Dataset(
        {
            "rms_error": ([*ax, "time", "state"], rms),
            "rms_final": ([*ax, "state"], rms[..., -1, :]),
            "rms_horizontal_final": (ax, np.hypot(rms[..., -1, iN], rms[..., -1, iE])),
            "sigma_rms": ([*ax, "time", "state"], sig),
            "sigma_final": ([*ax, "state"], sig[..., -1, :]),
            "nees_mean": ([*ax, "time"], nees_m),
            "nees_time_mean": (ax, np.mean(nees_m, axis=-1)),
        }
    )
    mets.attrs = dict(ds.attrs)  # an append rewrites the group's attributes
    ds.close()
    mets.to_zarr(out / ZARR_NAME, mode="a", consolidated=False, zarr_format=2)
    return open_result(out)


def open_result(out: str | Path) -> xr.Dataset:
    """The study's Dataset, loaded into memory."""
    p = Path(out) / ZARR_NAME
    if not p.exists():
        raise InputError("no result.zarr here (not a study folder)", field="DIR", value=str(out))
    with xr.open_zarr(p, consolidated=False, zarr_format=2) as ds:
        return ds.load()
