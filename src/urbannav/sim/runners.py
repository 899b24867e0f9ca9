"""Sharing compiled closed loops between studies of the same static structure.

A closed loop is compiled for its static structure (sensor suite and the storage its schedules
need, filter kind,
mode, members, clock, record grid, dtype, aircraft) and its array shapes. Studies that agree on
all of these reuse one compiled program: :class:`RunnerCache` keys runners by the structure, and
:mod:`urbannav.city.pad` gives several cities common array shapes (masked padding) so that, e.g.,
the paper's tests 3, 5 and 6 share one program per filter column.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from urbannav.cache.programs import ProgramStore, StoredRunner
from urbannav.digest import UnstableKey, stable_digest
from urbannav.sensors import acquisition as smodels
from urbannav.sensors import types
from urbannav.sim.closed_loop import make_chunk_runner
from urbannav.sim.setup import Model


def _instance_structure(inst) -> Any:
    """A sensor instance without what the engine takes as traced inputs: its schedule
    (``Arrays.schedules``), its availability by class (``Arrays.noise``, honoured by every
    model), for models that draw through :mod:`urbannav.sensors.acquisition` (no acquisition
    of their own) its noise tables, and what its model's ``structure(inst)`` takes out (the
    settings it reads from ``NoiseParams.options``; e.g. GNSS: the NLOS option, the coupling,
    the mask and the sigma(el) parameters). Of its innovation gate only whether it has one
    (the threshold is ``Arrays.gates``)."""
    gate = 0.0 if math.isfinite(inst.gate_nis) else math.inf  # on / off
    out = dataclasses.replace(
        inst, schedule=None, rate_hz=0.0, delay_s=0.0, availability=(), gate_nis=gate
    )
    if not smodels.own_acquisition(inst):
        out = dataclasses.replace(out, sigma_table=(), filter_sigma_table=())
    return types.model(inst.model).structure(out)


def structure_key(model: Model) -> tuple:
    """Everything static that the compiled closed loop of ``model`` depends on."""
    s = model.scenario
    # the schedules (rates, phases, delays) are traced inputs: only the storage they need is
    # structure (model.capacity: delay-line entries, clone slots)
    return (
        tuple(_instance_structure(i) for i in model.suite),
        tuple(model.capacity),
        model.filt.kind,
        model.mode,
        model.filt.options,  # the estimator's own options (frozen, hashable)
        bool(s.vehicle.truth_process_noise),
        model.n_steps,
        model.record_every,
        float(model.dt_s),
        np.dtype(model.dtype).name,
        np.asarray(model.arrays.Q).tobytes(),
        s.vehicle.params,
        tuple(sorted(s.vehicle.overrides.items())),
        # the air: on/off, shear, turbulence, urban model (values are arrays); the filter's
        # state dimension (14 with filter.wind = "estimate")
        model.air,
        int(model.arrays.P0.shape[0]),
        # the true aircraft drawn per run (the 1-sigmas are traced)
        model.arrays.dispersion is not None,
    )


#: runners a :class:`RunnerCache` keeps by default: the XLA CPU backend maps each compiled closed
#: loop's code into the process (800-1,700 memory mappings per program, measured on the
#: paper's scenarios), and Linux's ``vm.max_map_count`` (65,530 by default) is a hard limit,
#: past which the process dies with a segmentation fault inside XLA; 16 programs stay under
#: 30,000.
MAX_RUNNERS = 16


class RunnerCache:
    """Compiled runners by :func:`structure_key` (an explicit object, not module state).

    ``store``: a :class:`~urbannav.cache.programs.ProgramStore` to take compiled programs
    from and put them in (another process then neither traces nor compiles them); by default
    the one ``$URBANNAV_PROGRAM_DIR`` names (the command line enables it), else none. ``False``:
    none, whatever the environment. ``max_runners``: the least recently used runner is dropped
    (its compiled programs released) when a new structure would make more (see
    :data:`MAX_RUNNERS`); a dropped structure is compiled again when it comes back."""

    def __init__(
        self, store: ProgramStore | None | bool = None, max_runners: int = MAX_RUNNERS
    ) -> None:
        if max_runners < 1:
            raise ValueError(f"max_runners must be at least 1, not {max_runners}")
        self._runners: OrderedDict[tuple, Callable] = OrderedDict()
        self.max_runners = int(max_runners)
        if store is None:
            store = ProgramStore.from_environment()
        self.store: ProgramStore | None = store if isinstance(store, ProgramStore) else None

    def get(self, model: Model, *, record_gain: bool = False) -> Callable:
        """The runner of ``model``'s structure (``record_gain``: the Appendix B variant)."""
        key = (structure_key(model), bool(record_gain))
        if key in self._runners:
            self._runners.move_to_end(key)
            return self._runners[key]
        jitted = make_chunk_runner(model, record_gain=record_gain)
        runner: Callable = jitted
        if self.store is not None:
            try:
                digest = stable_digest(key)
            except UnstableKey:  # compiled the usual way, nothing stored
                digest = None
            if digest is not None:
                runner = StoredRunner(jitted, digest, self.store)
        self._runners[key] = runner
        while len(self._runners) > self.max_runners:
            self._runners.popitem(last=False)
        return runner

    def __len__(self) -> int:
        return len(self._runners)
