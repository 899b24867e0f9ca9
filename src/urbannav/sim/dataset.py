"""Monte Carlo records -> a labelled xarray Dataset (dims ``run``, ``time``, ``state``, ``sensor``)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import xarray as xr

from urbannav.config import dump_scenario
from urbannav.results import metrics
from urbannav.results.store import provenance
from urbannav.sim.closed_loop import diagnostic_names, sensor_truth_names
from urbannav.sim.setup import Model
from urbannav.states import STATE_NAMES


def to_dataset(rec: dict[str, np.ndarray], model: Model, *, seed: int) -> xr.Dataset:
    """Raw per-run records plus derived metrics (RMS error against time, final RMS, NEES)."""
    n_rec = rec["truth"].shape[1]
    time = np.arange(n_rec) * model.record_every * model.dt_s
    sensors = [inst.name for inst in model.suite]
    err = metrics.estimation_error(rec["truth"], rec["estimate"])
    rms = metrics.rms_over_runs(err)
    runs = rec["truth"].shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        nis_mean = rec["nis_sum"] / np.where(rec["nis_count"] > 0, rec["nis_count"], np.nan)
    ds = xr.Dataset(
        {
            "truth": (("run", "time", "state"), rec["truth"]),
            "estimate": (("run", "time", "state"), rec["estimate"]),
            "std": (("run", "time", "state"), rec["std"]),
            "nees": (("run", "time"), rec["nees"]),
            "alt_class": (("run", "time"), rec["alt_class"].astype(np.int32)),
            "sl_class": (("run", "time"), rec["sl_class"].astype(np.int32)),
            "available": (("run", "time", "sensor"), rec["available"].astype(bool)),
            "nis_mean": (("run", "sensor"), nis_mean),
            "nis_count": (("run", "sensor"), rec["nis_count"].astype(np.int32)),
            "rms_error": (("time", "state"), rms),
            "rms_final": (("state",), rms[-1]),
            "sigma_rms": (("time", "state"), metrics.mean_sigma(rec["std"])),
            "nees_mean": (("time",), np.mean(rec["nees"], axis=0)),
        },
        coords={
            "run": np.arange(runs),
            "time": time,
            "state": list(STATE_NAMES),
            "sensor": sensors,
        },
    )
    if "wind_truth" in rec:  # the air (urbannav.wind): NED wind at the truth, its estimate
        ds["wind_truth"] = (("run", "time", "wind_axis"), rec["wind_truth"])
        ds = ds.assign_coords(wind_axis=["w_N", "w_E", "w_D"])
    if "wind_estimate" in rec:
        ds["wind_estimate"] = (("run", "time", "wind_axis_h"), rec["wind_estimate"])
        ds["wind_std"] = (("run", "time", "wind_axis_h"), rec["wind_std"])
        ds = ds.assign_coords(wind_axis_h=["w_N", "w_E"])
    if "gate_tested" in rec:  # the innovation gates: counts from the start to each record
        ds["gate_tested"] = (("run", "time", "sensor"), rec["gate_tested"].astype(np.int32))
        ds["gate_rejected"] = (("run", "time", "sensor"), rec["gate_rejected"].astype(np.int32))
    if "aux_estimate" in rec:  # the estimator's own states (the INS's IMU biases)
        ds["aux_estimate"] = (("run", "time", "aux_state"), rec["aux_estimate"])
        ds["aux_std"] = (("run", "time", "aux_state"), rec["aux_std"])
        ds = ds.assign_coords(aux_state=list(model.filt.estimator.aux_state_names))
    if "sensor_truth" in rec:  # the sensors' error processes (an IMU's biases)
        names = [f"{sensor}_{n}" for sensor, n in sensor_truth_names(model)]
        ds["sensor_truth"] = (("run", "time", "sensor_state"), rec["sensor_truth"])
        ds = ds.assign_coords(sensor_state=names)
    if "diag" in rec:  # the sensors' per-step diagnostics, one variable each: gnss_hdop, ...
        names = diagnostic_names(model)
        for c, (sensor, name) in enumerate(names):
            ds[f"{sensor}_{name}"] = (("run", "time"), np.asarray(rec["diag"])[:, :, c])
    s = model.scenario
    attrs: dict[str, Any] = {
        "scenario_toml": dump_scenario(s),
        "scenario_name": s.name,
        "seed": int(seed),
        "filter_kind": s.filter.kind,
        "filter_mode": model.mode,
        "particles": int(getattr(model.filt.options, "particles", 0)),
        "filter_options": json.dumps(model.filt.options.model_dump()),
        "dt_s": model.dt_s,
        "dtype": np.dtype(model.dtype).name,
        # NEES over the filter's state: 14 dof with filter.wind = "estimate"
        "nees_band_95": list(metrics.nees_band(runs, int(model.arrays.P0.shape[0]))),
    }
    attrs.update(provenance())
    ds.attrs = attrs
    return ds
