"""The package's import graph has no cycle (lazy imports inside functions included), and the
command line is a leaf: no library module imports ``meshtwin.cli``."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "meshtwin"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(name: str, modules: set[str]) -> str | None:
    """The longest prefix of a dotted name that is a module of the package."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """{module: modules of the package it imports, at any level of its code}."""
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    modules = set(files)
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".")[: len(mod.split(".")) - node.level + (1 if is_pkg else 0)]
                    prefix = ".".join(base + ([node.module] if node.module else []))
                else:
                    prefix = node.module or ""
                targets = [prefix] + [f"{prefix}.{a.name}" for a in node.names]
            for t in targets:
                if t.startswith("meshtwin"):
                    hit = _resolve(t, modules)
                    if hit and hit != mod:
                        edges.add(hit)
        graph[mod] = edges
    return graph


def _parents(mod: str) -> set[str]:
    """The packages whose ``__init__`` Python runs before ``mod`` (not cycles of ours)."""
    parts = mod.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules, or None. An edge from a package's ``__init__`` to
    its own submodules, or from a module to a package above it, is not followed (Python runs
    those in a defined order)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if n in _parents(m) or m in _parents(n):
                continue
            if state.get(n) == 1:
                return stack[stack.index(n) :] + [n]
            if n not in state and (c := visit(n)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_the_cycle_finder_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a"}}) is None
    assert find_cycle({"p": {"p.x"}, "p.x": {"p"}}) is None  # package and its submodule


def test_the_graph_sees_lazy_imports():
    graph = import_graph()
    # the benchmark imports the twin recipe inside a function
    assert "meshtwin.recipe" in graph["meshtwin.benchmark.twins"]


def test_no_import_cycle_in_the_package():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_library_module_imports_the_command_line():
    graph = import_graph()
    offenders = [
        m
        for m, edges in graph.items()
        if not m.startswith("meshtwin.cli")
        and m != "meshtwin.__main__"
        and any(e.startswith("meshtwin.cli") for e in edges)
    ]
    assert offenders == []


def test_only_the_parallel_adapter_imports_dask():
    """Dask is reached through meshtwin.parallel alone (a thin adapter, as for Sionna RT)."""
    offenders = []
    for path in PKG.rglob("*.py"):
        if _module_name(path) == "meshtwin.parallel":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or ""]
            if any(n.split(".")[0] in ("dask", "distributed") for n in names):
                offenders.append(_module_name(path))
    assert offenders == []
