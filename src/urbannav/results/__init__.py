"""Results on disk: one run = one folder with a Zarr store (through xarray) and manifest.json."""

from urbannav.results.store import provenance, read_result, write_result

__all__ = ["provenance", "read_result", "write_result"]
