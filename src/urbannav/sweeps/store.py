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

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from urbannav.digest import named_arrays_digest, text_digest
from urbannav.errors import InputError
from urbannav.filters import registry
from urbannav.precision import scenario_dtype
from urbannav.results import metrics
from urbannav.results.store import _json_attrs, provenance
from urbannav.sensors import acquisition as sensor_models
from urbannav.sensors.suite import build_suite
from urbannav.sim import closed_loop
from urbannav.sim.dataset import to_dataset
from urbannav.sim.montecarlo import MICRO_BATCH, chunk_bounds
from urbannav.states import STATE_NAMES
from urbannav.sweeps.study import Study
from urbannav.sweeps.tasks import RUN_FIELDS, gated_sensors

ZARR_NAME = "result.zarr"
TASKS_LOG = "tasks.jsonl"
ERRORS_LOG = "errors.log"
MANIFEST_NAME = "manifest.json"
STUDY_COPY = "study.toml"

_INT_FIELDS = ("alt_class", "sl_class")
_STATE_FIELDS = ("truth", "estimate", "std")


#: Per-run fields that only a point study (``urbannav run``) keeps: their dimensions after
#: ``run`` (the sensors differ between the points of a sweep, so a sweep drops them).
POINT_FIELDS = {
    "available": ("time", "sensor"),
    "nis_sum": ("sensor",),
    "nis_count": ("sensor",),
    "wind_truth": ("time", "wind_axis"),
    "wind_estimate": ("time", "wind_axis_h"),
    "wind_std": ("time", "wind_axis_h"),
    "gate_tested": ("time", "sensor"),
    "gate_rejected": ("time", "sensor"),
    "aux_estimate": ("time", "aux_state"),
    "aux_std": ("time", "aux_state"),
    "sensor_truth": ("time", "sensor_state"),
}
#: a gated sensor's counts in a sweep: ``<sensor>_gate_tested``, ``<sensor>_gate_rejected``
GATE_COUNTS = ("tested", "rejected")
WIND_AXIS = ["w_N", "w_E", "w_D"]
WIND_AXIS_H = ["w_N", "w_E"]


def _run_dims(study: Study, name: str) -> list[str]:
    """Dimensions of a per-run variable: the axes, ``run``, ``time`` (and ``state``); a point
    study's extra fields: :data:`POINT_FIELDS`."""
    if name in POINT_FIELDS:
        return [a.name for a in study.axes] + ["run", *POINT_FIELDS[name]]
    return (
        [a.name for a in study.axes]
        + ["run", "time"]
        + (["state"] if name in _STATE_FIELDS else [])
    )


def _dtype(study: Study, name: str) -> np.dtype:
    """Stored dtype of a per-run field. A sweep: float64 (its points may differ in precision),
    int8 classes. A point study: the scenario's precision, int32 classes and counts, boolean
    availability (what ``urbannav run`` always wrote)."""
    if not study.full:
        return np.dtype(np.int8) if name in _INT_FIELDS else np.dtype(np.float64)
    if name in _INT_FIELDS or name in ("nis_count", "gate_tested", "gate_rejected"):
        return np.dtype(np.int32)
    if name == "available":
        return np.dtype(bool)
    return np.dtype(scenario_dtype(study.points[0].scenario))


def _fill(dtype: np.dtype) -> Any:
    if dtype == np.dtype(bool):
        return False
    return -1 if np.issubdtype(dtype, np.integer) else np.nan


def point_fields(study: Study) -> tuple[str, ...]:
    """The :data:`POINT_FIELDS` a point study records (none for a sweep): availability and
    NIS of every sensor; the wind at the truth with a ``[wind]`` or ``filter.wind =
    "estimate"``, its estimate and 1-sigma with the latter; the innovation gates' counts with
    a gated sensor (as ``sim.closed_loop.Record``)."""
    if not study.full:
        return ()
    s = study.points[0].scenario
    out = ["available", "nis_sum", "nis_count"]
    if s.wind is not None or s.filter.wind == "estimate":
        out.append("wind_truth")
    if s.filter.wind == "estimate":
        out += ["wind_estimate", "wind_std"]
    if any(
        sec.gate_sigma is not None or sec.gate_probability is not None
        for sec in s.sensors.values()
        if sec.enabled
    ):
        out += ["gate_tested", "gate_rejected"]
    if aux_state_names(study):
        out += ["aux_estimate", "aux_std"]
    if sensor_state_names(study):
        out.append("sensor_truth")
    return tuple(out)


def aux_state_names(study: Study) -> list[str]:
    """The point study's estimator states beyond the paper's 12 (the INS's IMU biases)."""
    s = study.points[0].scenario
    return list(registry.build(s.filter.kind, s.filter.options()).aux_state_names)


def sensor_state_names(study: Study) -> list[str]:
    """``<sensor>_<name>`` of the point study's sensors' recorded error processes (an IMU's
    biases), as ``sim.closed_loop.sensor_truth_names``."""
    s = study.points[0].scenario
    return [
        f"{inst.name}_{n}"
        for inst in build_suite(s.sensors, s.montecarlo.dt_s)
        for n in sensor_models.truth_names(inst)
    ]


def sensor_names(study: Study) -> list[str]:
    """The point study's sensors (the ``sensor`` dimension), in the scenario's order."""
    return [
        inst.name
        for inst in build_suite(
            study.points[0].scenario.sensors, study.points[0].scenario.montecarlo.dt_s
        )
    ]


def diag_fields(study: Study) -> tuple[str, ...]:
    """``<sensor>_<name>`` of the sensors' per-step diagnostics (e.g. GNSS satellites, HDOP)
    over every point, in order of appearance (a point without one keeps its fill, NaN); in a
    sweep also ``<sensor>_gate_tested`` and ``<sensor>_gate_rejected`` of every gated sensor
    (:func:`urbannav.sweeps.tasks.gated_sensors`; a point study keeps them with a sensor
    axis, :data:`POINT_FIELDS`)."""
    out: list[str] = []
    for p in study.points:
        names = [
            f"{inst.name}_{n}"
            for inst in build_suite(p.scenario.sensors, p.scenario.montecarlo.dt_s)
            for n in sensor_models.diagnostic_names(inst)
        ]
        if not study.full:
            names += [f"{g}_gate_{c}" for g in gated_sensors(p.scenario) for c in GATE_COUNTS]
        out += [n for n in names if n not in out]
    return tuple(out)


def fingerprint(study: Study) -> str:
    """Hash of everything that determines the arrays (points' scenarios, axes, micro-batch)."""
    text = study.fingerprint_text() + f"\n#micro={MICRO_BATCH}"
    if not study.full and any(gated_sensors(p.scenario) for p in study.points):
        # a gated sweep's store holds the gates' counts (fourteenth session on): a folder made
        # before, without them, is another study to --resume (one line, exit 2; no traceback)
        text += "\n#gate_counts"
    return text_digest(text)


def tasks_of(study: Study) -> list[tuple[int, int, int]]:
    """``(point number, start, stop)`` of every task, points in order, runs in chunks."""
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
    if study.full:  # the grid exactly as sim.dataset.to_dataset writes it
        s = study.points[0].scenario
        coords["time"] = np.arange(n_time) * s.output.record_every_steps * s.montecarlo.dt_s
        coords["sensor"] = sensor_names(study)
        fields = point_fields(study)
        if "wind_truth" in fields:
            coords["wind_axis"] = WIND_AXIS
        if "wind_estimate" in fields:
            coords["wind_axis_h"] = WIND_AXIS_H
        if "aux_estimate" in fields:
            coords["aux_state"] = aux_state_names(study)
        if "sensor_truth" in fields:
            coords["sensor_state"] = sensor_state_names(study)
    return coords


def create(out: Path, study: Study, study_text: str, fp: str) -> None:
    """A new study folder with an empty (fill-valued) store and a manifest."""
    import dask.array as da  # deferred: dask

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
        dt = _dtype(study, name)
        data[name] = (dims, da.full(shape, _fill(dt), dtype=dt, chunks=chunks))
    for name in diag_fields(study):
        shape = [*shape_ax, study.runs, n_time]
        chunks = [1] * len(shape_ax) + [cr, n_time]
        dt = _dtype(study, name)
        data[name] = (_run_dims(study, name), da.full(shape, _fill(dt), dt, chunks=chunks))
    coords = _coords(study, n_time, dt_rec)
    sizes = {"time": n_time, **{k: len(v) for k, v in coords.items() if k != "time"}}
    for name in point_fields(study):  # a point study: the whole record of each run
        tail = [sizes[d] for d in POINT_FIELDS[name]]
        dt = _dtype(study, name)
        arr = da.full(
            [study.runs, *tail], _fill(dt), dtype=dt, chunks=[cr, *(max(n, 1) for n in tail)]
        )
        data[name] = (_run_dims(study, name), arr)
    ds = xr.Dataset(data, coords=coords)
    ds.attrs = {
        "kind": "urbannav.run" if study.full else "urbannav.sweep",
        "study_name": study.spec.name,
        "study_toml": study_text,
        "fingerprint": fp,
        "axes": json.dumps([a.name for a in study.axes]),
        "seed": int(study.seed),
    }
    ds.attrs.update(provenance())
    out.mkdir(parents=True)
    (out / STUDY_COPY).write_text(study_text)
    ds.to_zarr(out / ZARR_NAME, mode="w", compute=False, consolidated=False, zarr_format=2)
    write_manifest(out, study, fp, complete=False)


def write_manifest(out: Path, study: Study, fp: str, *, complete: bool, **extra: Any) -> None:
    man = {
        "kind": "urbannav.run" if study.full else "urbannav.sweep",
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


def verify_done(
    out: Path,
    study: Study,
    done: dict[tuple[int, int], dict[str, Any]],
    log: Any = None,
) -> dict[tuple[int, int], dict[str, Any]]:
    """The logged tasks whose stored region still matches the digest logged with it (an entry
    without one, written before digests were logged, is kept). A task whose chunks cannot be
    read or no longer match (a damaged or replaced chunk file) is left out, so ``--resume``
    computes it again; ``log(text)`` is told why."""
    if not done:
        return done
    ok: dict[tuple[int, int], dict[str, Any]] = {}
    with xr.open_zarr(out / ZARR_NAME, consolidated=False, zarr_format=2) as ds:
        per_run = [k for k in ds.data_vars if "run" in ds[k].dims]
        for key, e in done.items():
            want = e.get("sha256")
            if want is None:
                ok[key] = e
                continue
            pi, a = key
            b = int(e["stop"])
            sel: dict[str, Any] = {
                ax.name: i for ax, i in zip(study.axes, study.points[pi].index, strict=True)
            }
            sel["run"] = slice(a, b)
            try:
                got = {k: ds[k].isel(sel).values for k in per_run}
                # the fields the task wrote: a sweep's points may lack some diagnostics
                got = {k: v for k, v in got.items() if k in e.get("fields", got)}
                why = (
                    ""
                    if named_arrays_digest(got) == want
                    else "its stored arrays do not match the task log"
                )
            except Exception as ex:  # noqa: BLE001  # any unreadable chunk is recomputed
                why = f"unreadable ({type(ex).__name__}: {ex})"
            if not why:
                ok[key] = e
            elif log is not None:
                log(f"{out}: point {pi} runs {a}..{b - 1}: {why}; computing them again")
    return ok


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
    written = {}
    for name in (*RUN_FIELDS, *(k for k in rec if k not in RUN_FIELDS)):
        dims = _run_dims(study, name)
        arr = np.asarray(rec[name]).astype(_dtype(study, name))
        written[name] = arr
        data[name] = (dims, arr.reshape((1,) * len(idx) + arr.shape))
    xr.Dataset(data).to_zarr(out / ZARR_NAME, region=region, consolidated=False, zarr_format=2)
    entry = {
        "point": point,
        "start": start,
        "stop": stop,
        "index": list(idx),
        "labels": {k: str(v) for k, v in study.points[point].labels.items()},
        "time": time.time(),
        # what --resume checks the stored region against (a damaged chunk is run again)
        "sha256": named_arrays_digest(written),
        "fields": sorted(written),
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


def finalize_point(out: Path, study: Study, model: Any) -> xr.Dataset:
    """A point study's metrics (``urbannav run``): the stored runs go through
    :func:`urbannav.sim.dataset.to_dataset` (the Dataset ``urbannav run`` returns: RMS error
    against time, final RMS, filter sigma, NEES, NIS per sensor; attributes: the resolved
    scenario, filter, provenance), plus a sweep's per-point metrics (``rms_horizontal_final``,
    ``sigma_final``, ``nees_time_mean``). ``model``: the point's built model (sensor names,
    recording grid, the filter's options and state dimension)."""
    with xr.open_zarr(out / ZARR_NAME, consolidated=False, zarr_format=2) as ds:
        stored = set(ds.data_vars)
        rec = {k: ds[k].values for k in (*RUN_FIELDS, *point_fields(study))}
        names = closed_loop.diagnostic_names(model)
        if names:
            rec["diag"] = np.stack([ds[f"{a}_{b}"].values for a, b in names], axis=-1)
        attrs = dict(ds.attrs)
    full = to_dataset(rec, model, seed=study.seed)
    iN, iE = STATE_NAMES.index("x_N"), STATE_NAMES.index("x_E")
    rms_f = full["rms_final"].values
    new = {k: (full[k].dims, full[k].values) for k in full.data_vars if k not in stored}
    new["rms_horizontal_final"] = ((), np.hypot(rms_f[iN], rms_f[iE]))
    new["sigma_final"] = (("state",), full["sigma_rms"].values[-1])
    new["nees_time_mean"] = ((), np.mean(full["nees_mean"].values))
    mets = xr.Dataset(new)
    mets.attrs = {**attrs, **_json_attrs(dict(full.attrs)), "kind": "urbannav.run"}
    mets.to_zarr(out / ZARR_NAME, mode="a", consolidated=False, zarr_format=2)
    back = open_result(out)
    back.attrs.update(full.attrs)  # in memory as to_dataset made them (lists, not JSON text)
    return back


def open_result(out: str | Path) -> xr.Dataset:
    """The study's Dataset, loaded into memory."""
    p = Path(out) / ZARR_NAME
    if not p.exists():
        raise InputError("no result.zarr here (not a study folder)", field="DIR", value=str(out))
    with xr.open_zarr(p, consolidated=False, zarr_format=2) as ds:
        return ds.load()
