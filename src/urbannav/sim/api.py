"""One study from a scenario to a results folder (``urbannav run``)."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

import xarray as xr

from urbannav import precision
from urbannav.config import Scenario
from urbannav.results.store import check_writable, write_result
from urbannav.sim.dataset import to_dataset
from urbannav.sim.model import Model, build_model
from urbannav.sim.montecarlo import simulate
from urbannav.sim.runners import RunnerCache


def partial_dir_for(out_dir: str | Path) -> Path:
    """Where the completed chunks of an unfinished run into ``out_dir`` are kept."""
    out = Path(out_dir)
    return out.parent / f".{out.name}.partial"


def run_study(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
    cache: RunnerCache | None = None,
    model: Model | None = None,
    log: Callable[[str], None] | None = None,
) -> xr.Dataset:
    """Simulate ``scenario`` (``[montecarlo]`` runs, chunks, seed) and, if ``out_dir`` is given,
    write the result there atomically. Returns the Dataset.

    ``cache`` shares compiled closed loops between calls; ``model`` a prebuilt
    :func:`build_model` of ``scenario`` (e.g. with a padded city). ``log(text)``: messages
    (a saved chunk of an interrupted run that had to be computed again).

    The precision is the scenario's ``[montecarlo] precision``: a float64 study is built and run
    with JAX's 64-bit mode on in this thread (:func:`urbannav.precision.x64_scope`); a prebuilt
    ``model`` whose arrays are not of its precision is refused (exit 2)."""
    if out_dir is not None:
        check_writable(out_dir, overwrite=overwrite)
    with precision.x64_scope(precision.needs_x64(scenario)):
        if model is None:
            model = build_model(scenario)
        precision.check_model(model)
    mc = scenario.montecarlo
    pdir = partial_dir_for(out_dir) if out_dir is not None else None
    if pdir is not None and pdir.exists() and overwrite and not resume:
        shutil.rmtree(pdir)
    t0 = time.perf_counter()
    rec = simulate(
        model,
        runs=mc.runs,
        chunk_runs=min(mc.chunk_runs, mc.runs),
        seed=mc.seed,
        partial_dir=pdir,
        resume=resume,
        on_chunk=on_chunk,
        runner=cache.get(model) if cache is not None else None,
        log=log,
    )
    elapsed = time.perf_counter() - t0
    ds = to_dataset(rec, model, seed=mc.seed)
    ds.attrs["elapsed_s"] = elapsed
    if out_dir is not None:
        manifest = {
            "kind": "urbannav.run",
            "scenario": scenario.name,
            "runs": mc.runs,
            "seed": mc.seed,
            "filter": scenario.filter.kind,
            "mode": model.mode,
            "elapsed_s": elapsed,
            "variables": sorted(ds.data_vars),
        }
        write_result(ds, out_dir, manifest=manifest, overwrite=overwrite)
        if pdir is not None:
            shutil.rmtree(pdir, ignore_errors=True)
    return ds
