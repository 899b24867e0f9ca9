"""Study files: a base scenario crossed with axes of field values (``urbannav sweep``).

A study is a TOML file::

    name = "lte_rate_delay"
    base = "../scenarios/paper/test4.toml"   # relative to the study file
    runs = 100                                # Monte Carlo runs per point (montecarlo.runs)
    seed = 2016                               # montecarlo.seed of every point
    chunk_runs = 25                           # runs per task (the unit of work and of resume)
    set = ["filter.particles=250"]            # overrides applied to every point
    share_suites = false                      # true: one program for points whose sensors
                                              # differ (urbannav.sweeps.share)

    [[axes]]                                  # one field, a list of values
    name = "filter"
    path = "filter.kind"
    values = ["ekf", "enkf"]

    [[axes]]                                  # several fields paired (zip), one value row each
    name = "lte"
    paths = ["sensors.lte.rate_hz", "sensors.lte.delay_s"]
    values = [[0.25, 4.0], [1.0, 1.0]]
    labels = ["0.25 Hz / 4 s", "1 Hz / 1 s"]

Axes are crossed (Cartesian product, first axis slowest); fields paired inside one axis are
zipped. The path ``base`` swaps the base scenario file itself (e.g. an environment axis). A
point's scenario is its base with the study's ``set`` and then the point's values applied, and
``montecarlo.runs`` / ``seed`` / ``chunk_runs`` from the study. :func:`load_study` validates
every point (schema and the subpackage checks of ``urbannav validate``) before anything runs;
a bad point is reported with its axis values and field.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from urbannav.config import (
    Scenario,
    _toml_value,
    apply_sets,
    dump_scenario,
    parse_set,
    read_toml,
    scenario_from_dict,
)
from urbannav.errors import InputError
from urbannav.sim.setup import check_scenario
from urbannav.sim.world import WorldCache
from urbannav.sweeps.share import share_suites

AxisValue = bool | int | float | str


class Axis(BaseModel):
    """One study axis (a dimension of the result)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., description="dimension name in the result")
    path: str | None = Field(None, description="scenario field path, or 'base'")
    paths: list[str] | None = Field(None, description="several field paths, paired (zip)")
    values: list[Any] = Field(..., min_length=1)
    labels: list[str] | None = None

    @model_validator(mode="after")
    def _shape(self) -> Axis:
        if (self.path is None) == (self.paths is None):
            raise ValueError("give exactly one of 'path' or 'paths'")
        if not self.name.replace("_", "").isalnum() or self.name[0].isdigit():
            raise ValueError("name must be letters, digits and '_' (not first a digit)")
        if self.name in ("run", "time", "state", "point"):
            raise ValueError(f"name '{self.name}' is reserved")
        if self.paths is not None:
            if not self.paths:
                raise ValueError("'paths' is empty")
            for i, row in enumerate(self.values):
                if not isinstance(row, list) or len(row) != len(self.paths):
                    raise ValueError(
                        f"values[{i}] must be a list of {len(self.paths)} (one per path)"
                    )
        for row in self.values:
            for v in row if isinstance(row, list) else [row]:
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError("values must be finite")
                if isinstance(v, dict | list):
                    raise ValueError("a value must be a number, a string or a boolean")
        if self.labels is not None and len(self.labels) != len(self.values):
            raise ValueError(f"needs {len(self.values)} labels (got {len(self.labels)})")
        if len({repr(v) for v in self.values}) != len(self.values):
            raise ValueError("values repeat")
        return self

    @property
    def field_paths(self) -> list[str]:
        return [self.path] if self.path is not None else list(self.paths or [])

    def rows(self) -> list[list[Any]]:
        """One list of field values (one per path) per point of this axis."""
        return [list(v) if self.paths is not None else [v] for v in self.values]

    def coord_labels(self) -> list[Any]:
        """The dimension's index values: labels, else the values (single path), else text."""
        if self.labels is not None:
            return list(self.labels)
        if self.path is not None:
            vals = list(self.values)
            if all(isinstance(v, bool) for v in vals) or all(isinstance(v, str) for v in vals):
                return vals
            if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
                return [float(v) for v in vals]
            return [str(v) for v in vals]
        return [
            ", ".join(f"{p}={v}" for p, v in zip(self.paths or [], row, strict=True))
            for row in self.values
        ]


class StudySpec(BaseModel):
    """The top level of a study file."""

    model_config = ConfigDict(extra="forbid")

    name: str = ""
    description: str = ""
    base: str = Field(..., description="base scenario file (relative to the study file)")
    runs: int | None = Field(None, ge=1, description="Monte Carlo runs per point")
    seed: int | None = Field(None, ge=0)
    chunk_runs: int | None = Field(None, ge=1, description="runs per task")
    set: list[str] = Field(default_factory=list, description="overrides for every point")
    share_suites: bool = Field(
        False,
        description="give every point the union of the study's sensors (the missing ones never "
        "available) so that points with different suites share one compiled program "
        "(urbannav.sweeps.share)",
    )
    axes: list[Axis] = Field(..., min_length=1)

    @model_validator(mode="after")
    def _unique(self) -> StudySpec:
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ValueError("axis names repeat")
        return self


class Point:
    """One point of the study: its index per axis, its labels, its scenario."""

    def __init__(
        self, index: tuple[int, ...], labels: dict[str, Any], scenario: Scenario, base_dir: str
    ):
        self.index = index
        self.labels = labels
        self.scenario = scenario
        self.base_dir = base_dir

    def describe(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.labels.items())


class Study:
    """A validated study: its spec, the file it came from, every point's scenario.

    ``full``: a point study (:func:`point_study`, ``urbannav run``): no axes, one point, and the
    store keeps the whole record of each run (sensor availability, NIS, wind) in the
    scenario's own precision, as ``urbannav run`` always wrote it."""

    def __init__(self, spec: StudySpec, file: str, points: list[Point], *, full: bool = False):
        self.spec = spec
        self.file = file
        self.points = points
        self.full = full

    @property
    def axes(self) -> list[Axis]:
        return self.spec.axes

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def runs(self) -> int:
        return self.points[0].scenario.montecarlo.runs

    @property
    def seed(self) -> int:
        return self.points[0].scenario.montecarlo.seed

    @property
    def chunk_runs(self) -> int:
        return self.points[0].scenario.montecarlo.chunk_runs

    def fingerprint_text(self) -> str:
        """Everything that determines the result (for resume checks)."""
        parts = [f"axes={[(a.name, a.field_paths, a.coord_labels()) for a in self.axes]}"]
        parts += [f"# point {p.index}\n{dump_scenario(p.scenario)}" for p in self.points]
        if self.full:  # a point study's store holds more than a sweep's: never resumed as one
            parts.append("#point-study")
        return "\n".join(parts)


def point_study(scenario: Scenario, base_dir: str | None = None, *, name: str = "") -> Study:
    """The one-point study of ``urbannav run``: ``scenario`` (validated already) with no axes,
    run by the sweeps engine like any study (tasks of ``montecarlo.chunk_runs`` runs, task log,
    resume, executors). ``base_dir``: the folder the scenario's relative paths refer to (None:
    the working directory). Its result has the dimensions ``run``, ``time``, ``state`` (and
    ``sensor``), no study axes."""
    spec = StudySpec.model_construct(
        name=name or scenario.name,
        description="",
        base="",
        runs=scenario.montecarlo.runs,
        seed=scenario.montecarlo.seed,
        chunk_runs=scenario.montecarlo.chunk_runs,
        set=[],
        axes=[],
    )
    return Study(spec, "", [Point((), {}, scenario, base_dir)], full=True)  # type: ignore[arg-type]


def _set_expr(path: str, value: Any) -> str:
    return f"{path}={_toml_value(value)}"


def _resolve(base_dir: Path, p: str) -> Path:
    q = Path(p)
    return q if q.is_absolute() else base_dir / q


def study_from_dict(
    data: dict[str, Any],
    *,
    file: str = "",
    base_dir: str | Path = ".",
    runs: int | None = None,
    sets: Sequence[str] = (),
) -> Study:
    """Validate a parsed study mapping and every point of it. ``runs`` overrides the study's;
    ``sets`` (``path=value``, as ``--set``) are appended to the study's ``set`` (applied to every
    point before its axis values, so an axis still wins on the fields it varies)."""
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        loc = ".".join(str(x) for x in e["loc"])
        axes = data.get("axes") if isinstance(data, dict) else None
        if e["loc"][:1] == ("axes",) and len(e["loc"]) > 1 and isinstance(axes, list):
            i = e["loc"][1]
            if isinstance(i, int) and i < len(axes) and isinstance(axes[i], dict):
                loc = f"axes[{i}] ({axes[i].get('name', '?')})" + (
                    "." + ".".join(str(x) for x in e["loc"][2:]) if len(e["loc"]) > 2 else ""
                )
        msg = e["msg"].removeprefix("Value error, ")
        raise InputError(msg, file=file, field=loc or "study") from None
    if runs is not None:
        spec = spec.model_copy(update={"runs": runs})
    if sets:
        spec = spec.model_copy(update={"set": [*spec.set, *sets]})
    bdir = Path(base_dir)
    for expr in spec.set:
        parse_set(expr)  # syntax
    for a in spec.axes:
        for p in a.field_paths:
            if p == "base":
                if a.paths is not None and len(a.paths) > 1:
                    raise InputError(
                        "'base' cannot be paired with other paths",
                        file=file,
                        field=f"axes ({a.name}).paths",
                    )
                for v in a.values:
                    if not isinstance(v, str) or not _resolve(bdir, v).is_file():
                        raise InputError(
                            "base scenario file not found",
                            file=file,
                            field=f"axes ({a.name}).values",
                            value=v,
                        )
            elif not p or any(not k for k in p.split(".")):
                raise InputError(
                    "empty field path", file=file, field=f"axes ({a.name}).path", value=p
                )
    base_cache: dict[Path, dict[str, Any]] = {}

    def base_of(path: Path) -> dict[str, Any]:
        if path not in base_cache:
            base_cache[path] = read_toml(path)
        return base_cache[path]

    points: list[Point] = []
    worlds = WorldCache()  # the points' cities and routes, each made once
    ranges = [range(len(a.values)) for a in spec.axes]
    for idx in itertools.product(*ranges):
        labels: dict[str, Any] = {}
        base_path = _resolve(bdir, spec.base)
        sets: list[str] = []
        for a, i in zip(spec.axes, idx, strict=True):
            labels[a.name] = a.coord_labels()[i]
            for p, v in zip(a.field_paths, a.rows()[i], strict=True):
                if p == "base":
                    base_path = _resolve(bdir, v)
                else:
                    sets.append(_set_expr(p, v))
        where = "point (" + ", ".join(f"{k}={v}" for k, v in labels.items()) + ")"
        mc = []
        if spec.runs is not None:
            mc.append(f"montecarlo.runs={spec.runs}")
        if spec.seed is not None:
            mc.append(f"montecarlo.seed={spec.seed}")
        if spec.chunk_runs is not None:
            mc.append(f"montecarlo.chunk_runs={spec.chunk_runs}")
        try:
            raw = apply_sets(base_of(base_path), [*spec.set, *sets, *mc])
            _check_paths_exist(base_of(base_path), sets)
            s = check_scenario(
                scenario_from_dict(raw), str(base_path.parent), worlds=worlds
            ).scenario
        except InputError as err:
            raise InputError(
                err.message,
                file=file,
                field=f"{where}: {err.field}".rstrip(": "),
                value=err.value,
            ) from None
        points.append(Point(idx, labels, s, str(base_path.parent)))
    _check_common(points, file)
    if spec.share_suites:
        shared = share_suites([p.scenario for p in points])
        for p, sc in zip(points, shared, strict=True):
            p.scenario = sc
    return Study(spec, file, points)


def _check_paths_exist(base: dict[str, Any], sets: list[str]) -> None:
    """An axis path must name a field of the schema: unknown keys are caught by the schema's
    ``extra=forbid``; this catches a path into a sensor that the base does not have (which would
    silently create a sensor with no type)."""
    for expr in sets:
        keys, _ = parse_set(expr)
        if keys[0] == "sensors" and len(keys) > 2 and keys[1] not in base.get("sensors", {}):
            raise InputError(
                "no such sensor in the base scenario", field=".".join(keys[:2]), value=keys[1]
            )


def _check_common(points: list[Point], file: str) -> None:
    """All points must share the recording grid (the ``time`` dimension of the result)."""
    ref = points[0].scenario
    grid = (ref.n_steps, ref.output.record_every_steps, ref.montecarlo.dt_s, ref.montecarlo.runs)
    for p in points[1:]:
        s = p.scenario
        g = (s.n_steps, s.output.record_every_steps, s.montecarlo.dt_s, s.montecarlo.runs)
        if g != grid:
            raise InputError(
                "every point must share duration_s, dt_s, record_every_steps and runs "
                f"(first point: {grid})",
                file=file,
                field=f"point ({p.describe()})",
                value=g,
            )


def load_study(path: str | Path, *, runs: int | None = None, sets: Sequence[str] = ()) -> Study:
    """Read and validate a study file (every point). Raises :class:`InputError` (exit 2).
    ``runs`` and ``sets`` override the study's (see :func:`study_from_dict`)."""
    p = Path(path)
    data = read_toml(p)
    return study_from_dict(data, file=str(path), base_dir=p.parent, runs=runs, sets=sets)
