"""Results store: read back identical, interrupted writes leave nothing, no overwrite."""

import json

import numpy as np
import pytest
import xarray as xr

from urbannav.errors import InputError
from urbannav.results import store


def _ds(seed=0):
    rng = np.random.default_rng(seed)
    return xr.Dataset(
        {
            "truth": (("run", "time", "state"), rng.normal(size=(3, 5, 12))),
            "alt_class": (("run", "time"), rng.integers(1, 4, size=(3, 5)).astype(np.int32)),
        },
        coords={
            "run": np.arange(3),
            "time": np.arange(5) * 0.1,
            "state": [f"s{i}" for i in range(12)],
        },
        attrs={"seed": 7, "scenario": {"a": [1, 2]}, "note": "x"},
    )


def test_round_trip(tmp_path):
    ds = _ds()
    out = store.write_result(ds, tmp_path / "r", manifest={"kind": "test"})
    back = store.read_result(out)
    xr.testing.assert_identical(back.drop_attrs(), ds.drop_attrs())
    assert back.attrs["seed"] == 7 and json.loads(back.attrs["scenario"]) == {"a": [1, 2]}
    assert store.read_manifest(out)["kind"] == "test"


def test_existing_folder_not_overwritten(tmp_path):
    out = store.write_result(_ds(0), tmp_path / "r")
    with pytest.raises(InputError):
        store.write_result(_ds(1), out)
    np.testing.assert_array_equal(store.read_result(out).truth.values, _ds(0).truth.values)
    store.write_result(_ds(1), out, overwrite=True)
    np.testing.assert_array_equal(store.read_result(out).truth.values, _ds(1).truth.values)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_interrupted_write_leaves_no_folder(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_zarr", boom)
    with pytest.raises(KeyboardInterrupt):
        store.write_result(_ds(), tmp_path / "r")
    assert list(tmp_path.iterdir()) == []


def test_interrupted_overwrite_keeps_old(tmp_path, monkeypatch):
    out = store.write_result(_ds(0), tmp_path / "r")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_zarr", boom)
    with pytest.raises(RuntimeError):
        store.write_result(_ds(1), out, overwrite=True)
    np.testing.assert_array_equal(store.read_result(out).truth.values, _ds(0).truth.values)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_provenance_keys():
    p = store.provenance()
    assert set(p) >= {"urbannav_version", "git_revision", "jax_version", "jax_backend"}
