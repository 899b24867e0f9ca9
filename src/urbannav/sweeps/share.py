"""One compiled program for the points of a study whose sensor suites differ (``share_suites``).

A closed loop is compiled for its sensor suite (``urbannav.sim.runners.structure_key``), so a
study whose points carry different sensors (the paper's matrix: test 1 has AHRS, ADS and GPS,
test 3 adds the IMU, LTE and two vision sensors, test 4 drops GPS) compiles one program per
suite. With ``share_suites = true`` every point gets the union of the study's sensors: a sensor
that a point lacks (or has disabled) is added to it as a copy of the first point's that has it
(or of its own disabled section), enabled, with ``availability = "none"`` (Tables 5-6 by ALT/SL class: false everywhere). Such a sensor never
delivers a measurement, its updates are masked out (``valid`` is false), it takes its analysis
key behind the point's own sensors (:func:`urbannav.sim.streams.analysis_key_index`) and its
noise from its own named stream, so the point computes what it computed without it, up to
floating-point rounding (the shared program's array sizes differ: extra delay-line entries and
clone slots). The points then differ only in traced data (schedules, noise tables, availability,
padded cities) and share one compiled program.

The price is execution: the masked sensors' measurement and update work is still done every
step (under ``vmap`` a masked update is a select, not a skip). Worth it where compiling
dominates (few runs: the quick reproduction), not at the paper's 500 runs.

A sensor with its own acquisition (the GNSS receiver from the city's geometry, OTDOA from
towers) is added the same way: it honours the traced class availability too. With ``"none"``
the GNSS receiver computes nothing (a ``lax.cond`` on its availability, an unbatched flag) and
records NaN diagnostics, as a point without it does; OTDOA still evaluates its tower links
(masked) and records their counts.

Not added: a sensor whose type differs between points (the name then means two sensors).
"""

from __future__ import annotations

from collections.abc import Sequence

from urbannav.city.pad import city_shapes
from urbannav.config import Scenario, scenario_from_dict, scenario_to_dict
from urbannav.sensors.suite import build_suite
from urbannav.sim.setup import build_city


def share_suites(scenarios: Sequence[Scenario]) -> list[Scenario]:
    """``scenarios`` with every enabled sensor of any of them added, never available, to those
    that lack it (see the module docstring). Returns new scenarios; the inputs are unchanged."""
    donors: dict[str, dict] = {}
    types: dict[str, set[str]] = {}
    for s in scenarios:
        for name, sec in s.sensors.items():
            if not sec.enabled:
                continue
            types.setdefault(name, set()).add(sec.type)
            if name not in donors:
                donors[name] = sec.model_dump(mode="json", exclude_none=True, by_alias=True)
    addable = {n: d for n, d in donors.items() if len(types[n]) == 1}
    out = []
    for s in scenarios:
        missing = [n for n in addable if n not in s.sensors or not s.sensors[n].enabled]
        if not missing:
            out.append(s)
            continue
        data = scenario_to_dict(s)
        sensors = data.setdefault("sensors", {})
        for n in missing:
            # a disabled section of the point's own (same type) keeps its own settings
            own_cfg = sensors.get(n)
            base = own_cfg if own_cfg and own_cfg.get("type") == addable[n]["type"] else addable[n]
            sensors[n] = {**base, "enabled": True, "availability": "none"}
        out.append(scenario_from_dict(data))
    return out


def city_padding(study) -> dict[int, dict[str, list[int]]]:
    """Point -> city array shapes: the points whose sensor suites agree get their cities padded
    to common shapes (masked padding: results unchanged), so that they share one compiled
    closed loop (the reproduction's tests 3, 5, 6 and the reference; with ``share_suites``
    every point of the study)."""
    groups: dict[str, list[int]] = {}
    for pi, p in enumerate(study.points):
        suite = build_suite(p.scenario.sensors, p.scenario.montecarlo.dt_s)
        key = repr([(i.name, tuple(i.idx)) for i in suite])
        groups.setdefault(key, []).append(pi)
    pad: dict[int, dict[str, list[int]]] = {}
    for members in groups.values():
        if len(members) < 2:
            continue
        shapes = [
            city_shapes(build_city(study.points[pi].scenario, study.points[pi].base_dir))
            for pi in members
        ]
        target = {}
        for name in shapes[0]:
            dims = [s[name] for s in shapes]
            if len({len(d) for d in dims}) == 1:
                target[name] = [max(d[i] for d in dims) for i in range(len(dims[0]))]
        for pi in members:
            pad[pi] = target
    return pad
