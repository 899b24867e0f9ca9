"""The results store: ``DIR/result.zarr`` (xarray Dataset) + ``DIR/manifest.json``.

A result is written into a temporary sibling folder and renamed into place only when it is
complete, so an interrupted write leaves no output folder, and an existing folder is never
replaced unless ``overwrite=True``. Dataset attributes carry the fully resolved scenario
(TOML text), the seed, the package version, the git revision, the JAX version and backend.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import uuid
from pathlib import Path
from typing import Any

import jax
import xarray as xr

from urbannav.errors import InputError

ZARR_NAME = "result.zarr"
MANIFEST_NAME = "manifest.json"


def _git_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = out.stdout.strip()
    if out.returncode != 0 or not rev:
        return "unknown"
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        cwd=here,
        capture_output=True,
        text=True,
        timeout=5,
        check=False,
    ).stdout.strip()
    return rev + ("+dirty" if dirty else "")


def provenance() -> dict[str, str]:
    """Package version, git revision, JAX version, backend and device kind."""
    dev = jax.devices()[0]
    return {
        "urbannav_version": importlib.metadata.version("urbannav"),
        "git_revision": _git_revision(),
        "jax_version": jax.__version__,
        "jax_backend": jax.default_backend(),
        "device": getattr(dev, "device_kind", str(dev)),
    }


def check_writable(out_dir: str | Path, *, overwrite: bool) -> Path:
    """Fail early (exit 2) when ``out_dir`` exists and may not be replaced."""
    out = Path(out_dir)
    if out.exists() and not overwrite:
        raise InputError(
            "output folder exists; pass --overwrite to replace it", field="-o", value=str(out)
        )
    if out.exists() and not out.is_dir():
        raise InputError("output path exists and is not a folder", field="-o", value=str(out))
    return out


def _json_attrs(attrs: dict[str, Any]) -> dict[str, Any]:
    """Zarr attributes must be JSON: nested values are kept as JSON text."""
    out: dict[str, Any] = {}
    for k, v in attrs.items():
        if isinstance(v, str | int | float | bool):
            out[k] = v
        else:
            out[k] = json.dumps(v, sort_keys=True)
    return out


def write_result(
    ds: xr.Dataset,
    out_dir: str | Path,
    *,
    manifest: dict[str, Any] | None = None,
    overwrite: bool = False,
    extra_files: dict[str, bytes] | None = None,
) -> Path:
    """Write ``ds`` and ``manifest`` atomically into ``out_dir`` (see module docstring)."""
    out = check_writable(out_dir, overwrite=overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        tmp.mkdir()
        ds = ds.copy()
        ds.attrs = _json_attrs(dict(ds.attrs))
        ds.to_zarr(tmp / ZARR_NAME, mode="w", consolidated=False, zarr_format=2)
        man = dict(manifest or {})
        man.setdefault("files", [ZARR_NAME, *(extra_files or {}).keys()])
        (tmp / MANIFEST_NAME).write_text(json.dumps(man, indent=2, sort_keys=True, default=str))
        for name, data in (extra_files or {}).items():
            (tmp / name).write_bytes(data)
        move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def move_into_place(tmp: Path, out: Path) -> None:
    """Rename the complete folder ``tmp`` to ``out``; an existing ``out`` is moved aside first
    and removed only after the rename, so a failure never leaves neither."""
    if out.exists():
        old = out.parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)


def read_result(out_dir: str | Path) -> xr.Dataset:
    """Load a written result back into memory as the same xarray Dataset."""
    out = Path(out_dir)
    store = out / ZARR_NAME
    if not store.exists():
        raise InputError("no result here (missing result.zarr)", file=str(out))
    ds = xr.open_zarr(store, consolidated=False).load()
    ds.close()
    return ds


def read_manifest(out_dir: str | Path) -> dict[str, Any]:
    """The manifest of a written result."""
    p = Path(out_dir) / MANIFEST_NAME
    if not p.exists():
        raise InputError("no manifest.json here", file=str(out_dir))
    return json.loads(p.read_text())
