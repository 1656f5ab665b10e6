"""The package's layers: every import points down, no import cycles, no cycle-breakers.

Every module of ``rmp_drake`` belongs to the layer its subpackage names. A module may
import its own subpackage and the layers below it, never a layer above it or a peer of
the same rank; imports inside functions count like the others (they only defer the
cycle). The package root (``rmp_drake/__init__.py``, ``_exports.py``) maps exported names
to their modules lazily and imports nothing else.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rmp_drake"

#: Subpackages by rank, lowest first; subpackages of one rank may not import each other.
LAYERS: list[tuple[str, ...]] = [
    ("core",),
    ("geometry",),
    ("kinematics",),
    ("systems",),
    ("builder",),
    ("perception", "evaluation", "visualization", "scenario"),
    ("yumi",),
    ("simulation",),
    ("benchmark",),
    ("section51",),
    ("cli",),
]
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}
ROOT_MODULES = {"rmp_drake", "rmp_drake._exports"}
#: At most this many modules side by side in one folder.
MAX_MODULES_PER_FOLDER = 13


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imported_modules(name: str) -> set[str]:
    """Every rmp_drake module ``name`` imports, anywhere in its source (its own excluded)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [
                f"{module}.{alias.name}" if f"{module}.{alias.name}" in MODULES else module
                for alias in node.names
            ]
        else:
            continue
        found.update(t for t in targets if t in MODULES)
    found.discard(name)
    return found


GRAPH = {name: imported_modules(name) for name in MODULES}


def layer(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_is_in_a_layer():
    unknown = sorted(n for n in MODULES if n not in ROOT_MODULES and layer(n) not in RANK)
    assert not unknown, f"modules outside every layer (add them to LAYERS): {unknown}"


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """The imports of ``graph`` that do not point to the importer's layer or a lower one."""
    violations = []
    for name, imports in graph.items():
        if name in ROOT_MODULES:
            violations += [
                f"{name} -> {t} (the root imports lazily)" for t in imports - ROOT_MODULES
            ]
            continue
        for target in imports:
            if target in ROOT_MODULES or layer(target) == layer(name):
                continue
            if RANK[layer(target)] >= RANK[layer(name)]:
                violations.append(f"{name} -> {target}")
    return sorted(violations)


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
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
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_imports_point_down():
    violations = upward_imports(GRAPH)
    assert not violations, "imports that do not point to a lower layer:\n" + "\n".join(violations)


def test_no_import_cycles():
    assert not import_cycles(GRAPH)


def test_the_checks_find_an_upward_import_a_peer_import_and_a_cycle():
    graph = {
        "rmp_drake.core.rmp": {"rmp_drake.cli"},  # upward, and a cycle with the next
        "rmp_drake.cli": {"rmp_drake.core.rmp"},
        "rmp_drake.scenario.io": {"rmp_drake.evaluation.clearance"},  # a peer
        "rmp_drake.evaluation.clearance": set(),
        "rmp_drake.yumi.model": {"rmp_drake.scenario.io", "rmp_drake.yumi.controller"},
        "rmp_drake.yumi.controller": set(),
    }
    assert upward_imports(graph) == [
        "rmp_drake.core.rmp -> rmp_drake.cli",
        "rmp_drake.scenario.io -> rmp_drake.evaluation.clearance",
    ]
    assert import_cycles(graph) == [["rmp_drake.cli", "rmp_drake.core.rmp"]]


def test_imports_inside_functions_and_type_checking_blocks_count(tmp_path, monkeypatch):
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from rmp_drake.cli import main\n"
        "def f():\n    from rmp_drake.yumi.model import build_yumi_scene\n"
    )
    path = tmp_path / "probe.py"
    path.write_text(source)
    monkeypatch.setitem(MODULES, "rmp_drake.core.probe", path)
    assert imported_modules("rmp_drake.core.probe") == {"rmp_drake.cli", "rmp_drake.yumi.model"}


@pytest.mark.parametrize("name", sorted(set(MODULES) - ROOT_MODULES))
def test_no_module_getattr(name):
    # A module __getattr__ resolves names lazily: outside the package root it hides a
    # cycle or keeps an old name alive. (TYPE_CHECKING imports are in GRAPH like any
    # other import, so one that hides a cycle fails test_no_import_cycles.)
    tree = ast.parse(MODULES[name].read_text())
    for node in tree.body:
        defined = [node.name] if isinstance(node, ast.FunctionDef) else []
        if isinstance(node, ast.Assign):
            defined = [t.id for t in node.targets if isinstance(t, ast.Name)]
        assert "__getattr__" not in defined, f"{name} defines a module __getattr__"


def test_folders_stay_small():
    folders: dict[Path, int] = {}
    for path in MODULES.values():
        if path.name != "__init__.py":
            folders[path.parent] = folders.get(path.parent, 0) + 1
    crowded = {str(f.relative_to(PACKAGE.parent)): n for f, n in folders.items()}
    crowded = {f: n for f, n in crowded.items() if n > MAX_MODULES_PER_FOLDER}
    assert not crowded, f"folders with more than {MAX_MODULES_PER_FOLDER} modules: {crowded}"
