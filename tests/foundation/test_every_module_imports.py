"""Every module of the package imports in a fresh interpreter.

A runtime dependency that ``pyproject.toml`` does not declare (issue 29: ``networkx``, imported
inside ``city/streets.py``) then fails here, at once and by name, in CI's fresh virtual
environment (``.ci/run``), instead of in the one test that happens to reach it. Function-local
imports of third-party packages are checked too: they are read from each module's source with
``ast`` and imported, except the benchmark peers that only ``urbannav bench`` needs (the
``[bench]`` extra; ``bench.py`` refuses without them in one line).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import urbannav

ROOT = Path(urbannav.__file__).resolve().parent
PYPROJECT = ROOT.parents[1] / "pyproject.toml"
#: imported only by ``urbannav bench`` (``[project.optional-dependencies] bench``)
BENCH_ONLY = {"filterpy", "stonesoup"}


def _modules() -> list[str]:
    names = [urbannav.__name__]
    for info in pkgutil.walk_packages(urbannav.__path__, prefix=urbannav.__name__ + "."):
        names.append(info.name)
    return sorted(names)


def _third_party_imports() -> dict[str, set[str]]:
    """Top-level names of every absolute import in the package's source -> the files."""
    found: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                tops = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                tops = [node.module.split(".")[0]]
            else:
                continue
            for top in tops:
                if top != "urbannav" and top not in sys.stdlib_module_names:
                    found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def test_walk_packages_finds_the_subpackages():
    names = _modules()
    for sub in ("urbannav.city.streets", "urbannav.sensors.types.gnss", "urbannav.cli.main"):
        assert sub in names
    assert len(names) > 80


def test_every_module_imports_in_a_fresh_interpreter():
    """One subprocess imports every module (a fresh interpreter: nothing the test session
    imported first can hide a missing dependency); it prints the failures, one a line."""
    code = (
        "import importlib, sys\n"
        "bad = []\n"
        f"for name in {_modules()!r}:\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as e:\n"
        "        bad.append(f'{name}: {type(e).__name__}: {e}')\n"
        "print('\\n'.join(bad))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=False
    )
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]


def test_every_function_local_third_party_import_is_installed():
    """Imports inside functions (deferred heavy dependencies) are not run by importing the
    module: find each one in the source and check it resolves."""
    missing = {
        top: sorted(files)
        for top, files in _third_party_imports().items()
        if top not in BENCH_ONLY and importlib.util.find_spec(top) is None
    }
    assert not missing, f"imported by the package but not installed: {missing}"


def test_every_third_party_import_is_declared():
    """Each third-party package the source imports is named in ``pyproject.toml``'s
    dependencies (the benchmark peers in the ``bench`` extra), by its distribution's name."""
    meta = tomllib.loads(PYPROJECT.read_text())["project"]
    declared = " ".join(meta["dependencies"]).lower()
    bench = " ".join(meta["optional-dependencies"]["bench"]).lower()
    # import name -> distribution name where they differ
    dist = {"mpl_toolkits": "matplotlib", "jaxlib": "jax", "yaml": "pyyaml"}
    undeclared = []
    for top in sorted(_third_party_imports()):
        name = dist.get(top, top).lower()
        where = bench if top in BENCH_ONLY else declared
        if name not in where:
            undeclared.append(top)
    assert not undeclared, f"imported but not declared in pyproject.toml: {undeclared}"
