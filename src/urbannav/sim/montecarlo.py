"""Monte Carlo over runs: keys, chunks sized to memory, resumable partial results.

Run ``i`` uses the key ``fold_in(PRNGKey(seed), i)``: it depends on the seed and ``i`` alone.
The computation itself always happens in micro-batches of :data:`MICRO_BATCH` runs, one call of
one compiled ``jit(vmap(run))`` each: XLA's results for a run depend on the batch shape it was
computed in (float rounding in reductions), never on its position or its neighbours, so fixing the
batch shape makes results independent of the chunk size, the order of chunks, and how many
chunks run at once. A chunk (the unit of saving and resuming, ``chunk_runs`` runs) is covered by
micro-batches; a short one is padded with the keys of the following run indices (computed and
discarded). Completed chunks are saved as ``.npz`` files in a partial folder, so an interrupted
study keeps them and ``resume`` computes only the missing ones.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from urbannav.errors import InputError
from urbannav.sim.closed_loop import Record, make_chunk_runner
from urbannav.sim.model import Model

#: Runs per compiled call (the vmapped batch shape); fixed so results never depend on chunking.
MICRO_BATCH = 8


def run_keys(seed: int, start: int, stop: int) -> jax.Array:
    """Keys of runs ``start..stop-1``: ``fold_in(PRNGKey(seed), i)`` (shape (stop-start, 2))."""
    base = jax.random.PRNGKey(seed)
    idx = np.arange(start, stop, dtype=np.uint32)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(idx)


def chunk_bounds(runs: int, chunk_runs: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``0..runs-1`` in chunks of ``chunk_runs``."""
    return [(s, min(s + chunk_runs, runs)) for s in range(0, runs, chunk_runs)]


def _fingerprint(model: Model, runs: int, chunk_runs: int, seed: int) -> str:
    from urbannav.config import dump_scenario

    text = dump_scenario(model.scenario) + f"\n#runs={runs} chunk={chunk_runs} seed={seed}"
    text += f" dtype={np.dtype(model.dtype).name} micro={MICRO_BATCH}"
    return hashlib.sha256(text.encode()).hexdigest()


def _save_chunk(path: Path, rec: dict[str, np.ndarray]) -> None:
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **rec)
    tmp.rename(path)


def compute_runs(
    runner: Callable, model: Model, seed: int, start: int, stop: int
) -> dict[str, np.ndarray]:
    """Runs ``start..stop-1`` of ``model`` (Record fields, leading axis ``stop - start``), in
    micro-batches of :data:`MICRO_BATCH`; the same arrays whatever ``start`` and ``stop``."""
    n = stop - start
    pieces = []
    for b0 in range(start, stop, MICRO_BATCH):
        out: Record = runner(model.arrays, run_keys(seed, b0, b0 + MICRO_BATCH))
        pieces.append({k: np.asarray(v) for k, v in out._asdict().items() if v is not None})
    return {k: np.concatenate([p[k] for p in pieces])[:n] for k in pieces[0]}


def simulate(
    model: Model,
    *,
    runs: int,
    chunk_runs: int,
    seed: int,
    partial_dir: str | Path | None = None,
    resume: bool = False,
    on_chunk: Callable[[int, int], None] | None = None,
    runner: Callable | None = None,
) -> dict[str, np.ndarray]:
    """Run ``runs`` Monte Carlo runs of ``model``; returns the Record fields stacked over runs.

    ``partial_dir``: where completed chunks are kept (created; must be new unless ``resume``).
    ``on_chunk(done_runs, total_runs)`` is called after each chunk (progress bars).
    ``runner``: a compiled ``make_chunk_runner`` to reuse (same static structure as ``model``).
    """
    runner = make_chunk_runner(model) if runner is None else runner
    bounds = chunk_bounds(runs, chunk_runs)
    pdir = Path(partial_dir) if partial_dir is not None else None
    if pdir is not None:
        fp = _fingerprint(model, runs, chunk_runs, seed)
        meta = pdir / "partial.json"
        if pdir.exists():
            if not resume:
                raise InputError(
                    "an interrupted run is here; pass --resume to finish it or --overwrite",
                    field="-o",
                    value=str(pdir),
                )
            old = json.loads(meta.read_text()) if meta.exists() else {}
            if old.get("fingerprint") != fp:
                raise InputError(
                    "the interrupted run here was made with another scenario, seed or chunking",
                    field="--resume",
                    value=str(pdir),
                )
        else:
            pdir.mkdir(parents=True)
            meta.write_text(json.dumps({"fingerprint": fp, "runs": runs, "chunk_runs": chunk_runs}))
    parts: list[dict[str, np.ndarray]] = []
    done = 0
    for ci, (start, stop) in enumerate(bounds):
        f = pdir / f"chunk_{ci:05d}.npz" if pdir is not None else None
        if f is not None and f.exists():
            with np.load(f) as z:
                rec = {k: z[k] for k in z.files}
        else:
            rec = compute_runs(runner, model, seed, start, stop)
            if f is not None:
                _save_chunk(f, rec)
        parts.append(rec)
        done += stop - start
        if on_chunk is not None:
            on_chunk(done, runs)
    return {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}


def to_numpy_tree(tree: Any) -> Any:
    """Device arrays -> NumPy (for saving)."""
    return jax.tree_util.tree_map(np.asarray, tree)
