"""Every import points down (HOUSE.md, "The target"; issue 30).

The package's import graph is read from its source with ``ast``: every ``import`` and
``from ... import`` in ``src/urbannav`` (function-local ones too; relative imports resolved;
imports under ``if TYPE_CHECKING:`` skipped, they never run). It must have no circle between
modules, none between the subpackages of any package, and no import from a floor to a higher
one (or to another package on its own floor) in the layer order that ``docs/architecture.md``
("Layers") states; the test reads the order from there, so the two cannot disagree.

``URBANNAV_GRAPH_SRC`` points the test at another source tree's ``src`` folder (the manual check
that the old tree fails); the layer order is always this checkout's.
"""

from __future__ import annotations

import ast
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "architecture.md"
PACKAGE = "urbannav"

#: Module-to-module imports that still run up a floor, each with the move that removes it
#: (HOUSE.md's table). An entry that no longer occurs fails :func:`test_exceptions_still_needed`,
#: so the list only shrinks.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}


def src_root() -> Path:
    return Path(os.environ.get("URBANNAV_GRAPH_SRC") or REPO / "src")


def modules(src: Path, package: str = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under ``src/<package>``."""
    out = {}
    for p in sorted((src / package).rglob("*.py")):
        name = ".".join(p.relative_to(src).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = p
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for inner in node.body:
                skip.update(id(n) for n in ast.walk(inner))
    return skip


def import_graph(src: Path, package: str = PACKAGE) -> dict[str, dict[str, int]]:
    """Module -> {imported module of the package: line of the first such import}. ``from a.b
    import c`` is an import of ``a.b.c`` where that is a module, else of ``a.b``; a name that is
    not a module resolves to the longest module prefix."""
    mods = modules(src, package)

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, dict[str, int]] = {m: {} for m in mods}
    for m, path in mods.items():
        pkg = m if path.name == "__init__.py" else m.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        skip = _type_checking_nodes(tree)
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")
                    up = parts[: len(parts) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in mods]
                targets = subs + ([base] if len(subs) < len(node.names) else [])
            for t in targets:
                if t != package and not t.startswith(package + "."):
                    continue
                r = resolve(t)
                if r and r != m:
                    graph[m].setdefault(r, node.lineno)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def layers(doc: Path = DOC) -> list[list[str]]:
    """The floors, top first, from the numbered list of the "## Layers" section: each item's
    names are its backticked words before the first " — " (a description may follow)."""
    text = doc.read_text(encoding="utf-8")
    m = re.search(r"^## Layers\s*$(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert m, f'{doc} has no "## Layers" section'
    floors = []
    for line in m.group(1).splitlines():
        item = re.match(r"^\d+\.\s+(.*)$", line.strip())
        if item:
            head = item.group(1).split(" — ")[0]
            floors.append(re.findall(r"`([A-Za-z_][\w]*)`", head))
    assert floors and all(floors), f"no floors parsed from {doc}"
    return floors


def unit(module: str) -> str:
    """The top-level module or subpackage of the package a module belongs to (the package root
    ``urbannav`` itself for ``__init__.py``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def floor_of(floors: list[list[str]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for i, names in enumerate(floors):
        for n in names:
            assert n not in out, f"{n} is on two floors"
            out[n] = i
    return out


def upward_imports(
    graph: dict[str, dict[str, int]], floors: list[list[str]]
) -> list[tuple[str, str, int, str]]:
    """``(module, imported, line, why)`` of every import into the same or a higher floor
    (another top-level unit), or from or to a unit on no floor."""
    fl = floor_of(floors)
    bad = []
    for m, deps in sorted(graph.items()):
        for d, line in sorted(deps.items()):
            a, b = unit(m), unit(d)
            if a == b:
                continue
            if a not in fl or b not in fl:
                missing = a if a not in fl else b
                bad.append((m, d, line, f"`{missing}` is on no floor of the Layers section"))
            elif fl[a] >= fl[b]:
                where = "its own floor" if fl[a] == fl[b] else "a higher floor"
                bad.append((m, d, line, f"`{a}` imports `{b}`, on {where}"))
    return bad


def subpackage_graphs(graph: dict[str, dict[str, int]]) -> dict[str, dict[str, set[str]]]:
    """Per package, the graph between its direct children (a module, or a subpackage with every
    module under it); imports from or to the package's own ``__init__`` are left out."""
    packages = {m.rpartition(".")[0] for m in graph if "." in m} | {PACKAGE}
    out: dict[str, dict[str, set[str]]] = {}
    for p in sorted(packages):

        def child(m: str, p: str = p) -> str | None:
            if not m.startswith(p + "."):
                return None
            return p + "." + m[len(p) + 1 :].split(".")[0]

        g: dict[str, set[str]] = {}
        for m, deps in graph.items():
            cm = child(m)
            if cm is None:
                continue
            g.setdefault(cm, set())
            for d in deps:
                cd = child(d)
                if cd is not None and cd != cm and (m, d) not in KNOWN_UPWARD:
                    g[cm].add(cd)
        out[p] = g
    return out


def _known_removed(graph: dict[str, dict[str, int]]) -> dict[str, dict[str, int]]:
    return {
        m: {d: ln for d, ln in deps.items() if (m, d) not in KNOWN_UPWARD}
        for m, deps in graph.items()
    }


@pytest.fixture(scope="module")
def graph() -> dict[str, dict[str, int]]:
    return import_graph(src_root())


def _where(m: str, d: str, line: int) -> str:
    return f"{m} (line {line}) -> {d}"


def test_no_circle_between_modules(graph):
    found = circles({m: set(deps) for m, deps in graph.items()})
    assert not found, "import circles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_no_circle_between_subpackages(graph):
    found = []
    for p, g in subpackage_graphs(graph).items():
        found += [f"in {p}: " + ", ".join(c) for c in circles(g)]
    assert not found, "subpackage circles:\n" + "\n".join(found)


def test_every_import_points_down(graph):
    bad = upward_imports(_known_removed(graph), layers())
    assert not bad, "imports that do not point down (docs/architecture.md, Layers):\n" + "\n".join(
        f"{_where(m, d, line)}: {why}" for m, d, line, why in bad
    )


def test_every_top_level_unit_is_on_a_floor(graph):
    fl = floor_of(layers())
    missing = sorted({unit(m) for m in graph} - set(fl))
    assert not missing, f"add these to the Layers section of docs/architecture.md: {missing}"


def test_exceptions_still_needed(graph):
    stale = [k for k in KNOWN_UPWARD if k[1] not in graph.get(k[0], {})]
    assert not stale, f"these imports are gone: remove them from KNOWN_UPWARD: {stale}"


# ------------------------------------------------------------------ the checker on known answers
def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / PACKAGE / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_checker_finds_what_a_built_tree_holds(tmp_path):
    """A tree built here with one circle of two modules, one circle of two subpackages (through
    a function-local and a relative import), one import up a floor and one sideways: the checker
    finds exactly those (the truth is the tree as written, not the package)."""
    src = _write(
        tmp_path,
        {
            "__init__.py": "",
            "low/__init__.py": "",
            "low/a.py": "from urbannav.low import b\n",
            "low/b.py": "def f():\n    from . import a\n",
            "high/__init__.py": "",
            "high/x.py": "import urbannav.low.a\n",
            "side/__init__.py": "",
            "side/s.py": "from urbannav.other import thing\n",
            "other.py": (
                "from typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    import urbannav.high.x\n"
                "def g():\n    from urbannav.side import s\n"
            ),
            "sub/__init__.py": "",
            "sub/p/__init__.py": "",
            "sub/p/m.py": "from ..q import n\n",
            "sub/q/__init__.py": "",
            "sub/q/n.py": "from urbannav.sub.p import m\n",
        },
    )
    g = import_graph(src)
    assert g["urbannav.low.b"] == {"urbannav.low.a": 2}
    assert g["urbannav.other"] == {"urbannav.side.s": 5}  # the TYPE_CHECKING import skipped
    assert g["urbannav.sub.p.m"] == {"urbannav.sub.q.n": 1}
    mod_circles = circles({m: set(d) for m, d in g.items()})
    assert sorted(mod_circles) == [
        ["urbannav.low.a", "urbannav.low.b"],
        ["urbannav.other", "urbannav.side.s"],
        ["urbannav.sub.p.m", "urbannav.sub.q.n"],
    ]
    sub = subpackage_graphs(g)
    assert circles(sub["urbannav.sub"]) == [["urbannav.sub.p", "urbannav.sub.q"]]
    assert circles(sub["urbannav"]) == [["urbannav.other", "urbannav.side"]]
    floors = [["high"], ["side", "sub"], ["other"], ["low"]]
    bad = {(m, d): why for m, d, _, why in upward_imports(g, floors)}
    assert set(bad) == {("urbannav.other", "urbannav.side.s")}  # high.x -> low.a points down
    assert "higher floor" in bad[("urbannav.other", "urbannav.side.s")]
    sideways = upward_imports(g, [["high"], ["side", "other"], ["sub"], ["low"]])
    assert {(m, d) for m, d, _, _ in sideways} == {
        ("urbannav.side.s", "urbannav.other"),
        ("urbannav.other", "urbannav.side.s"),
    }
    assert all("its own floor" in why for *_, why in sideways)


def test_layers_parsed_from_the_doc(tmp_path):
    doc = tmp_path / "a.md"
    doc.write_text(
        "# t\n## Layers\n1. `cli` — the command line (`x` not a floor)\n2. `sim`, `wind`\n"
        "text\n3. `errors`\n## Next\n4. `nope`\n"
    )
    assert layers(doc) == [["cli"], ["sim", "wind"], ["errors"]]
