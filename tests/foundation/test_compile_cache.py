"""``urbannav.cache.xla``: the processes a command starts (local Dask workers) use its cache,
and ``URBANNAV_NO_COMPILE_CACHE`` turns off the one a parent exported. Each case runs in a fresh
interpreter, so this process's JAX configuration is never touched."""

from __future__ import annotations

import json
import os
import subprocess
import sys

CHILD = """
import json, subprocess, sys
import jax
from urbannav.cache import xla
got = xla.enable()
seen = subprocess.run(
    [sys.executable, "-c",
     "import json, jax; c = jax.config; print(json.dumps([c.jax_compilation_cache_dir, "
     "c.jax_persistent_cache_min_compile_time_secs, c.jax_persistent_cache_min_entry_size_bytes]))"],
    capture_output=True, text=True, check=True,
).stdout
print(json.dumps({"enabled": None if got is None else str(got),
                  "here": jax.config.jax_compilation_cache_dir,
                  "child": json.loads(seen)}))
"""


def _run(env_extra: dict[str, str]) -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("JAX_PERSISTENT_CACHE")
        and k not in ("JAX_COMPILATION_CACHE_DIR", "URBANNAV_NO_COMPILE_CACHE")
    }
    env.update(env_extra)
    p = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=300
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_started_process_inherits_the_cache(tmp_path):
    d = str(tmp_path / "cache")
    out = _run({"URBANNAV_CACHE_DIR": d})
    assert out["enabled"] == d and out["here"] == d
    # a process started afterwards (as a LocalCluster's worker is) reads the same settings
    assert out["child"] == [d, 0.5, 0]


def test_opting_out_turns_off_the_cache_a_parent_exported(tmp_path):
    d = str(tmp_path / "cache")
    out = _run(
        {"URBANNAV_CACHE_DIR": d, "JAX_COMPILATION_CACHE_DIR": d, "URBANNAV_NO_COMPILE_CACHE": "1"}
    )
    assert out["enabled"] is None and out["here"] is None
    assert out["child"][0] is None


def test_opting_out_leaves_a_cache_the_user_gave_jax_alone(tmp_path):
    mine = str(tmp_path / "users-own")
    out = _run(
        {
            "URBANNAV_CACHE_DIR": str(tmp_path / "cache"),
            "JAX_COMPILATION_CACHE_DIR": mine,
            "URBANNAV_NO_COMPILE_CACHE": "1",
        }
    )
    assert out["enabled"] is None and out["here"] == mine and out["child"][0] == mine
