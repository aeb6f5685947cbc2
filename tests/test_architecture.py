"""The package's import graph keeps the layers of ``docs/architecture.md``.

Every module of the installed package is parsed (not imported) and every
``import`` statement counts, wherever it stands: at module level, inside a
function, or under ``if TYPE_CHECKING:``. The test fails on

- an import cycle between modules;
- a core module importing a wing;
- a wing importing a layer that the table below does not allow;
- the use of another module's private name (``from m import _name`` or
  ``m._name``). A private name starts with ``_`` and is not a dunder. A private
  module (``insgnss._validate``, ``insgnss.io._text``) is internal to its parent
  package: any module inside that package may import it and use its public names.

The layers: the core is every flat top-level module (``insgnss.earth``,
``insgnss.ekf``, ``insgnss._validate``, ... and the package ``insgnss`` itself);
each subpackage is a wing. A new subpackage fails the test until it has a row in
``ALLOWED``.
"""

from __future__ import annotations

import ast
import importlib.util
import pkgutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import insgnss

ROOT = "insgnss"
CORE = "core"

# Which layers each layer may import (its own layer always included).
ALLOWED: dict[str, frozenset[str]] = {
    CORE: frozenset({CORE}),
    "gnss": frozenset({CORE, "gnss"}),
    "sim": frozenset({CORE, "gnss", "sim"}),
    "io": frozenset({CORE, "gnss", "io"}),  # gnss: GPS time (insgnss.gnss.time)
    "analysis": frozenset({CORE, "io", "analysis"}),
    "workflows": frozenset({CORE, "gnss", "io", "analysis", "workflows"}),
}

# Modules that may import a layer beyond their own row of ALLOWED, and which.
EXTRA: dict[str, frozenset[str]] = {
    # Workflows that are simulation studies: the job itself is to simulate data.
    "insgnss.workflows.survey_study": frozenset({"sim"}),
    # deep coupling is studied on simulated correlators: the tracking loops are closed
    # around the correlator simulator
    "insgnss.workflows.deep": frozenset({"sim"}),
}


@dataclass(frozen=True)
class Import:
    """One import edge: ``importer`` uses ``target`` (a module of the package)."""

    importer: str
    target: str
    line: int


@dataclass(frozen=True)
class PrivateUse:
    """``importer`` uses the private name ``name`` of module ``owner``."""

    importer: str
    owner: str
    name: str
    line: int


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def layer_of(module: str, wings: Iterable[str]) -> str:
    """The layer of a module: ``core``, or the wing (a subpackage's name) it is in."""
    parts = module.split(".")
    if len(parts) >= 2 and ".".join(parts[:2]) in set(wings):
        return parts[1]
    return CORE


def _resolve_relative(importer: str, is_package: bool, module: str | None, level: int) -> str:
    """The absolute name of ``from <level dots><module> import ...`` in ``importer``."""
    if level == 0:
        return module or ""
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _dotted(node: ast.expr) -> str | None:
    """``a.b.c`` for a chain of attribute accesses on a name, else None."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


def _may_use_private_module(importer: str, module: str) -> bool:
    """A private module is internal to its parent package."""
    parent = module.rsplit(".", 1)[0]
    return importer == parent or importer.startswith(parent + ".")


def scan(
    importer: str, is_package: bool, source: str, modules: Iterable[str]
) -> tuple[list[Import], list[PrivateUse]]:
    """The import edges and the private-name uses of one module's source."""
    known = set(modules)
    tree = ast.parse(source)
    edges: list[Import] = []
    private: list[PrivateUse] = []
    aliases: dict[str, str] = {}  # local name -> module of the package it is bound to

    def target_module(name: str) -> str | None:
        """The longest prefix of ``name`` that is a module of the package."""
        parts = name.split(".")
        for k in range(len(parts), 0, -1):
            candidate = ".".join(parts[:k])
            if candidate in known:
                return candidate
        return None

    def check_private_module(module: str, line: int) -> None:
        leaf = module.rsplit(".", 1)[-1]
        if _is_private(leaf) and not _may_use_private_module(importer, module):
            private.append(PrivateUse(importer, module.rsplit(".", 1)[0], leaf, line))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not (alias.name == ROOT or alias.name.startswith(ROOT + ".")):
                    continue
                mod = target_module(alias.name)
                if mod is None:
                    continue
                edges.append(Import(importer, mod, node.lineno))
                check_private_module(mod, node.lineno)
                if alias.asname:
                    aliases[alias.asname] = mod
                else:
                    aliases[ROOT] = ROOT  # ``import insgnss.x`` binds ``insgnss``
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_relative(importer, is_package, node.module, node.level)
            if not (base == ROOT or base.startswith(ROOT + ".")):
                continue
            base_mod = target_module(base)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                local = alias.asname or alias.name
                if full in known:  # ``from pkg import module``
                    edges.append(Import(importer, full, node.lineno))
                    check_private_module(full, node.lineno)
                    aliases[local] = full
                elif base_mod is not None:
                    edges.append(Import(importer, base_mod, node.lineno))
                    check_private_module(base_mod, node.lineno)
                    if _is_private(alias.name) and base_mod != importer:
                        private.append(PrivateUse(importer, base_mod, alias.name, node.lineno))
        elif isinstance(node, ast.Call):
            # importlib.import_module("insgnss.x") with a literal name
            func = _dotted(node.func)
            if (
                func in {"importlib.import_module", "import_module", "__import__"}
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
            ):
                mod = target_module(node.args[0].value)
                if mod is not None:
                    edges.append(Import(importer, mod, node.lineno))
                    check_private_module(mod, node.lineno)

    # Attribute uses ``alias._name`` and ``insgnss.x._name`` of another module.
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not _is_private(node.attr):
            continue
        dotted = _dotted(node.value)
        if dotted is None:
            continue
        head, _, rest = dotted.partition(".")
        if head not in aliases:
            continue
        owner = aliases[head] + ("." + rest if rest else "")
        if owner not in known or owner == importer:
            continue
        full = f"{owner}.{node.attr}"
        if full in known and _may_use_private_module(importer, full):
            continue  # a private submodule of the importer's own package
        private.append(PrivateUse(importer, owner, node.attr, node.lineno))
    return edges, private


def cycles(graph: Mapping[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """Each group of modules that import each other in a ring, with one shortest ring.

    Returns ``(ring, members)`` per strongly connected component of more than one
    module (or a module importing itself): ``ring`` starts and ends at the
    alphabetically first member, ``members`` lists the whole component.
    """
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)

    found = []
    for comp in sorted(components):
        start = comp[0]
        if len(comp) == 1 and start not in graph.get(start, ()):
            continue
        # breadth-first search inside the component for the shortest way back to start
        previous: dict[str, str] = {}
        frontier = [start]
        ring: list[str] = []
        while frontier and not ring:
            nxt = []
            for v in frontier:
                if start in graph.get(v, ()):
                    ring = [v]
                    while ring[-1] != start:
                        ring.append(previous[ring[-1]])
                    ring = [*reversed(ring), start]
                    break
                for w in sorted(graph.get(v, ())):
                    if w in comp and w not in previous and w != start:
                        previous[w] = v
                        nxt.append(w)
            frontier = nxt
        found.append((ring, comp))
    return found


def violations(sources: Mapping[str, tuple[str, bool]]) -> list[str]:
    """Readable violations of the rules, for sources ``{module: (text, is_package)}``."""
    wings = {m for m, (_, pkg) in sources.items() if pkg and m.count(".") == 1}
    graph: dict[str, set[str]] = {m: set() for m in sources}
    problems: list[str] = []
    for module, (text, is_package) in sorted(sources.items()):
        edges, private = scan(module, is_package, text, sources)
        for edge in edges:
            if edge.target != module:
                graph[module].add(edge.target)
            src, dst = layer_of(module, wings), layer_of(edge.target, wings)
            if src not in ALLOWED:
                problems.append(
                    f"{module}: layer {src!r} has no row in ALLOWED "
                    "(add it there and to docs/architecture.md)"
                )
                continue
            allowed = ALLOWED[src] | EXTRA.get(module, frozenset())
            if dst not in allowed:
                what = "a core module imports a wing" if src == CORE else "wrong layer"
                problems.append(
                    f"{module}:{edge.line}: imports {edge.target} ({what}: "
                    f"{src} may import {', '.join(sorted(allowed))}; not {dst})"
                )
        for use in private:
            problems.append(
                f"{module}:{use.line}: uses the private name {use.name} of {use.owner}"
            )
    for ring, members in cycles(graph):
        text = "import cycle: " + " -> ".join(ring)
        if len(members) > len(ring) - 1:
            text += f" (the modules {', '.join(members)} all reach each other)"
        problems.append(text)
    return sorted(set(problems))


def package_sources() -> dict[str, tuple[str, bool]]:
    """``{module: (source, is_package)}`` for every module of the installed package."""
    sources = {ROOT: (Path(insgnss.__file__).read_text(encoding="utf-8"), True)}
    for info in pkgutil.walk_packages(insgnss.__path__, prefix=ROOT + "."):
        spec = importlib.util.find_spec(info.name)
        assert spec is not None and spec.origin is not None, info.name
        sources[info.name] = (Path(spec.origin).read_text(encoding="utf-8"), info.ispkg)
    return sources


def test_the_walk_sees_the_whole_package():
    sources = package_sources()
    for name in ("insgnss.earth", "insgnss.ekf", "insgnss._validate", "insgnss.gnss.tight",
                 "insgnss.sim.scenarios", "insgnss.io.pos", "insgnss.workflows.realdata",
                 "insgnss.analysis.report"):
        assert name in sources, name
    edges = sum(len(scan(m, p, s, sources)[0]) for m, (s, p) in sources.items())
    assert edges > 50  # the package does import itself; an empty graph would pass anything


def test_package_keeps_its_layers():
    problems = violations(package_sources())
    assert not problems, "\n" + "\n".join(problems)


PLANTED = {
    "insgnss": ("from ._validate import check\n", True),
    "insgnss._validate": ("def check(): ...\ndef _helper(): ...\n", False),
    "insgnss.errors": ("def _transition(): ...\n", False),
    "insgnss.ekf": (
        "from typing import TYPE_CHECKING\n"
        "from . import errors as _errors\n"
        "from ._validate import check\n"  # allowed: public name of the kernel module
        "def _own(): ...\n"
        "x = _own()\n"  # allowed: its own private name
        "y = _errors._transition()\n"  # (d) attribute use of a private name
        "def run():\n"
        "    from .gnss import tight\n"  # (b) core imports a wing, inside a function
        "if TYPE_CHECKING:\n"
        "    from .smoother import Smoothed\n",
        False,
    ),
    "insgnss.smoother": (
        "import insgnss.ekf\n"
        "from insgnss._validate import _helper\n"  # (d) from-import of a private name
        "z = insgnss.ekf._own\n",  # (d) dotted attribute use
        False,
    ),
    "insgnss.gnss": ("", True),
    "insgnss.gnss.tight": ("from .. import ekf\n", False),
    "insgnss.io": ("", True),
    "insgnss.io._text": ("def lines(): ...\n", False),
    "insgnss.io.pos": ("from ._text import lines\nfrom ..sim import gnss\n", False),
    "insgnss.sim": ("", True),
    "insgnss.sim.gnss": ("", False),
    "insgnss.workflows": ("", True),
    "insgnss.workflows.realdata": ("from insgnss.io import _text\n", False),
    "insgnss.workflows.survey_study": ("from ..sim import gnss\n", False),
}


def test_the_checker_catches_planted_violations():
    problems = violations(PLANTED)
    expected = [
        "insgnss.ekf:6: uses the private name _transition of insgnss.errors",
        "insgnss.ekf:8: imports insgnss.gnss.tight (a core module imports a wing",
        "insgnss.smoother:2: uses the private name _helper of insgnss._validate",
        "insgnss.smoother:3: uses the private name _own of insgnss.ekf",
        "insgnss.io.pos:2: imports insgnss.sim.gnss (wrong layer",
        "insgnss.workflows.realdata:1: uses the private name _text of insgnss.io",
        "import cycle: insgnss.ekf -> insgnss.gnss.tight -> insgnss.ekf (the modules "
        "insgnss.ekf, insgnss.gnss.tight, insgnss.smoother all reach each other)",
    ]
    for text in expected:
        assert any(p.startswith(text) for p in problems), (text, problems)
    # the allowed uses stay silent: the kernel's public names, own private names,
    # a private module within its package, the simulation study importing sim
    assert len(problems) == len(expected), "\n".join(problems)


def test_cycle_report_names_the_modules_in_order():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [(["a", "b", "c", "a"], ["a", "b", "c"])]
    assert cycles({"a": {"a"}}) == [(["a", "a"], ["a"])]
    assert cycles({"a": {"b"}, "b": set()}) == []
