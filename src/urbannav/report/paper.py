"""``urbannav reproduce``: the paper's Secs. IV-V and Appendix B, end to end.

Runs the Table 3 matrix (tests 1-6) with the three filter columns of Tables 9-10 (EKF without
delay, EKF with delay compensation, ENKF with delay compensation), a constant-altitude reference
for Fig. 17 and the Appendix B gain study, then writes into the output folder:

- ``table9.csv/.md``, ``table10.csv/.md``: RMS x_N and x_E at t = 20 s beside the paper's values;
- ``fig12_open_space.png`` ... ``fig17_sinusoids.png``, ``figB1_gain_error.png`` and the
  environments ``fig6_realistic_city.png``, ``fig10_canyon.png``, ``fig11_realistic_path.png``;
- ``report.md``: each of the paper's conclusions checked against our numbers;
- ``runs/<test>_<column>/``: every study's full result (Zarr + manifest);
- ``manifest.json``: scale, timings, provenance.

Scales: ``quick`` (the default; minutes on a laptop) and ``paper`` (Table 7: 500 runs, 1000
members; Appendix B: 100 runs, N in {500, 1000, 5000, 10000}).
"""

from __future__ import annotations

import json
import shutil
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import xarray as xr

from urbannav.config import Scenario, load_scenario
from urbannav.errors import InputError
from urbannav.report import conclusions, figures, tables
from urbannav.report.published import COLUMNS, TABLE_OF_TEST
from urbannav.results.store import check_writable, move_into_place, provenance
from urbannav.sim.api import run_study
from urbannav.sim.model import build_model
from urbannav.sim.runners import RunnerCache, pad_cities

TESTS = tuple(f"test{i}" for i in range(1, 7))


class Scale(NamedTuple):
    """Sizes of one reproduction."""

    name: str
    ekf_runs: int
    enkf_runs: int
    particles: int
    gain_runs: int
    gain_particles: tuple[int, ...]
    gain_duration_s: float
    duration_s: float = 20.0  #: flight time of the matrix (Table 7: 20 s)
    #: studies of different structure run side by side (one compiles while another runs);
    #: 1 at paper scale so that each study's wall time is its own
    threads: int = 1


SCALES = {
    "quick": Scale("quick", 16, 8, 200, 8, (300, 3000), 3.0, threads=2),
    "paper": Scale("paper", 500, 500, 1000, 100, (500, 1000, 5000, 10000), 20.0),
    #: the whole pipeline in seconds of flight, for tests (not a reproduction)
    "smoke": Scale("smoke", 8, 8, 20, 8, (20, 40), 0.5, duration_s=2.0, threads=2),
}


def scenario_dir() -> Path:
    """The shipped ``scenarios/paper`` folder (installed wheel, or the source checkout)."""
    here = Path(__file__).resolve()
    packaged = here.parents[1] / "_scenarios" / "paper"
    if packaged.is_dir():
        return packaged
    for parent in here.parents:
        cand = parent / "scenarios" / "paper"
        if cand.is_dir():
            return cand
    raise InputError("cannot find the shipped scenarios/paper folder", field="reproduce")


def column_scenario(path: Path, column: str, scale: Scale) -> Scenario:
    """The scenario of one Table 9/10 column: filter kind and delay handling, runs, members."""
    kind, delay = COLUMNS[column]
    runs = scale.enkf_runs if kind == "enkf" else scale.ekf_runs
    sets = [
        f"filter.kind={kind}",
        f"filter.delay_compensation={'true' if delay else 'false'}",
        f"montecarlo.runs={runs}",
        f"filter.particles={scale.particles}",
        f"montecarlo.chunk_runs={max(8, min(64, runs))}",
        f"montecarlo.duration_s={scale.duration_s}",
    ]
    return load_scenario(path, sets)


def _constant_reference(path: Path, column: str, scale: Scale) -> Scenario:
    """Fig. 17's reference: the realistic city at a constant 75 m (test 5 with a centreline)."""
    s = column_scenario(path, column, scale)
    data = s.model_dump(mode="json", exclude_none=True)
    data["guidance"]["profile"] = "centreline"
    data["name"] = "constant75"
    from urbannav.config import scenario_from_dict

    return scenario_from_dict(data)


def _env_figures(out: Path) -> list[str]:
    from urbannav.city.generate import preset
    from urbannav.city.paths import path_from_spec
    from urbannav.city.render import render

    figs = [
        ("fig6_realistic_city.png", "realistic", None, "Realistic city (Fig. 6)"),
        (
            "fig10_canyon.png",
            "high-canyon",
            "centreline:75",
            "High canyon, constant 75 m (Fig. 10)",
        ),
        (
            "fig11_realistic_path.png",
            "realistic",
            "sinusoid-down:75",
            "Realistic city, sinusoid down from 75 m (Fig. 11)",
        ),
    ]
    for name, city, path, title in figs:
        render(preset(city), out / name, path=path and path_from_spec(path), title=title)
    return [f[0] for f in figs]


def reproduce(
    out_dir: str | Path,
    *,
    scale: str = "quick",
    overwrite: bool = False,
    log: Callable[[str], None] = print,
) -> Path:
    """Run the reproduction at ``scale`` into ``out_dir`` (written atomically: a temporary sibling
    folder renamed into place at the end; an existing folder is kept unless ``overwrite``)."""
    if scale not in SCALES:
        raise InputError(f"scale must be one of {', '.join(SCALES)}", field="--scale", value=scale)
    sc = SCALES[scale]
    out = check_writable(out_dir, overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    prov = provenance()  # the code that runs: taken now, not hours later at the end
    try:
        results, sinus, gain = _run_all(sc, tmp, timings, log)
        _write_outputs(sc, tmp, results, sinus, gain, timings, log)
        timings["total_s"] = time.perf_counter() - t_start
        man = {
            "kind": "urbannav.reproduce",
            "scale": sc._asdict(),
            "timings_s": timings,
            **prov,
        }
        (tmp / "manifest.json").write_text(json.dumps(man, indent=2, default=str))
        move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log(f"reproduction ({scale}) written to {out} in {timings['total_s']:.0f} s")
    return out


def _plan_of(arrays):
    from urbannav.vehicle.guidance import GuidancePlan

    return GuidancePlan(np.asarray(arrays.x_cmd), np.asarray(arrays.u_ff), np.asarray(arrays.K))


def _run_all(sc: Scale, tmp: Path, timings: dict[str, float], log):
    from urbannav.sim.gain_study import gain_study

    sdir = scenario_dir()
    jobs: list[tuple[str, str, Scenario]] = []
    for t in TESTS:
        for col in COLUMNS:
            jobs.append((t, col, column_scenario(sdir / f"{t}.toml", col, sc)))
    for col in COLUMNS:
        jobs.append(("constant75", col, _constant_reference(sdir / "test5.toml", col, sc)))
    # build every model, then give the cities of one suite structure common shapes so that
    # they share one compiled closed loop (tests 3, 5, 6 and the reference)
    shared: dict[str, tuple[Any, Any]] = {}  # test -> (guidance plan, city): same per column
    models = {}
    for t, c, s in jobs:
        if t in shared:
            m = build_model(s, plan=shared[t][0], city=shared[t][1])
        else:
            m = build_model(s)
            a = m.arrays
            shared[t] = (_plan_of(a), a.city)
        models[(t, c)] = m
    groups: dict[tuple, list[tuple[str, str]]] = {}
    from urbannav.sim.runners import structure_key

    for key, m in models.items():
        groups.setdefault(structure_key(m), []).append(key)
    for members in groups.values():
        padded = pad_cities([models[k].arrays.city for k in members])
        for k, c in zip(members, padded, strict=True):
            m = models[k]
            models[k] = m._replace(arrays=m.arrays._replace(city=c))
    scenarios = {(t, c): s for t, c, s in jobs}

    def run_group(members: list[tuple[str, str]]) -> list[tuple[str, str, xr.Dataset, float]]:
        # one structure per group: one compiled closed loop, reused by its studies in turn
        group_cache = RunnerCache()
        done = []
        for t, col in members:
            t0 = time.perf_counter()
            ds = run_study(
                scenarios[(t, col)],
                tmp / "runs" / f"{t}_{col}",
                cache=group_cache,
                model=models[(t, col)],
            )
            el = time.perf_counter() - t0
            xn, xe = tables.final_rms(ds)
            log(f"{t} {col}: RMS x_N {xn:.2f} m, x_E {xe:.2f} m ({el:.1f} s)")
            done.append((t, col, ds, el))
        return done

    def run_gain() -> tuple[dict, float]:
        t0 = time.perf_counter()
        g = gain_study(
            load_scenario(sdir / "test1.toml"),
            particles=sc.gain_particles,
            runs=sc.gain_runs,
            duration_s=sc.gain_duration_s,
        )
        el = time.perf_counter() - t0
        log(f"appendix B: {el:.1f} s")
        return g, el

    # Groups are independent (own compiled program, own keys): with ``sc.threads`` > 1 one
    # group compiles while another runs; the results are the same in any order.
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=sc.threads) as pool:
        gain_future = pool.submit(run_gain)
        futures = [pool.submit(run_group, members) for members in groups.values()]
        finished = [x for f in futures for x in f.result()]
        gain, timings["appendix_b"] = gain_future.result()
    results: dict[str, dict[str, xr.Dataset]] = {}
    by_key = {(t, col): (ds, el) for t, col, ds, el in finished}
    for t, col, _ in jobs:  # the matrix order, whatever order the groups finished in
        ds, el = by_key[(t, col)]
        timings[f"{t}_{col}"] = el
        results.setdefault(t, {})[col] = ds
    sinus = {
        "sinusoid up": results["test5"]["ekf_delay"],
        "sinusoid down": results["test6"]["ekf_delay"],
        "constant 75 m": results["constant75"]["ekf_delay"],
    }
    return results, sinus, gain


def _write_outputs(sc: Scale, tmp: Path, results, sinus, gain, timings, log) -> None:
    for num in (9, 10):
        tests_ = [t for t, n in TABLE_OF_TEST.items() if n == num]
        rows = tables.table_rows(results, tests_)
        title = f"Table {num}: RMS position error at t = 20 s ({sc.name} scale)"
        (tmp / f"table{num}.csv").write_text(tables.to_csv(rows))
        (tmp / f"table{num}.md").write_text(tables.to_markdown(rows, title))
    extra_rows = tables.table_rows(results, ["test5", "test6"])
    (tmp / "table_sinusoids.csv").write_text(tables.to_csv(extra_rows))
    names = {
        "test1": ("fig12_open_space.png", "RMS error, open space with GPS (Fig. 12)"),
        "test2": ("fig13_open_space_lte.png", "RMS error, open space with GPS and LTE (Fig. 13)"),
        "test3": ("fig15_high_canyon.png", "RMS error, high canyon, GPS + LTE + vision (Fig. 15)"),
        "test4": ("fig16_low_canyon.png", "RMS error, low canyon, LTE + vision (Fig. 16)"),
    }
    for t, (fname, title) in names.items():
        figures.rms_trajectories(results[t], title, tmp / fname)
    both = ("ekf_delay", "enkf_delay")
    figures.sigma_bounds(
        {c: results["test1"][c] for c in both},
        {c: results["test2"][c] for c in both},
        tmp / "fig14_lte_bounds.png",
    )
    figures.sinusoid_comparison(sinus, tmp / "fig17_sinusoids.png")
    figures.gain_error(gain["time_s"], gain["error"], tmp / "figB1_gain_error.png")
    np.savez(
        tmp / "appendix_b.npz",
        time_s=gain["time_s"],
        **{f"error_N{n}": v for n, v in gain["error"].items()},
        **{f"gain_norm_N{n}": v for n, v in gain["gain_norm"].items()},
    )
    try:
        _env_figures(tmp)
    except Exception as ex:  # noqa: BLE001 - a figure must not lose the study
        log(f"environment figures failed: {ex}")
    findings = [
        conclusions.lte_barely_changes_rms_but_shrinks_bounds(results),
        conclusions.enkf_starts_lower_then_drifts(results),
        conclusions.canyon_exceeds_open(results),
        conclusions.descending_first_best(sinus),
        conclusions.gain_error_falls_but_stays_large(gain["error"], gain["gain_norm"]),
    ]
    header = _report_header(sc, results, timings)
    (tmp / "report.md").write_text(conclusions.render(findings, header))


def _report_header(sc: Scale, results: dict[str, dict[str, Any]], timings: dict[str, float]) -> str:
    t9 = (Path("table9.md"), Path("table10.md"))
    return (
        f"# Reproduction of Rufa & Atkins (2016), {sc.name} scale\n\n"
        f"EKF columns: {sc.ekf_runs} runs; ENKF column: {sc.enkf_runs} runs x {sc.particles} "
        f"members; Appendix B: {sc.gain_runs} runs, N in {list(sc.gain_particles)}, "
        f"{sc.gain_duration_s:g} s. The paper used 500 runs x 1000 members (Table 7) and 100 runs "
        "for Appendix B.\n\n"
        f"Tables: [{t9[0]}]({t9[0]}), [{t9[1]}]({t9[1]}). Timings in manifest.json. "
        "Interpretations of the paper: docs/paper-notes.md in the source tree.\n"
    )
