"""The library's shape, checked on the real tree: every module in a package, no import cycles,
no Snakemake inside, and tools that do not lean on the test suite.

The import graph is built with ``ast`` from every import statement, at module level and inside
functions alike: an import moved into a function to dodge a cycle still counts, since the cycle
is still there (it only fails later, or in another order of imports).
"""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "workflow" / "scripts"
LIB = SCRIPTS / "locbench"
TOOLS = REPO / "tools"
TESTS = REPO / "tests"


def library_modules() -> dict[str, Path]:
    """Dotted name -> file of every library module (a package by its __init__.py)."""
    modules = {}
    for path in sorted(LIB.rglob("*.py")):
        parts = list(path.relative_to(SCRIPTS).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def imported_names(path: Path, module: str) -> list[tuple[str, int]]:
    """(absolute dotted name, line) of everything ``path`` imports, anywhere in the file; for
    ``from P import x`` both ``P`` and ``P.x`` (the latter names a submodule when one exists)."""
    is_package = path.name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.append((base, node.lineno))
            found += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    return found


def import_graph() -> dict[str, dict[str, int]]:
    """Library module -> {library module it imports: line}.

    Importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__`` first, so those are edges too,
    except the importer's own ancestors: their import has begun before the importer runs."""
    modules = library_modules()
    graph = {}
    for module, path in modules.items():
        edges = graph.setdefault(module, {})
        for name, line in imported_names(path, module):
            while name and name not in modules:  # P.x where x is a name, not a submodule
                name = name.rpartition(".")[0]
            while name and name != module:
                if name not in edges and not module.startswith(name + "."):
                    edges[name] = line
                name = name.rpartition(".")[0]
    return graph


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One cycle of ``graph`` as [m0, m1, ..., m0], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node):
        state[node] = 1
        path.append(node)
        for target in sorted(graph.get(node, {})):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_every_library_module_lives_in_a_package():
    flat = sorted(p.name for p in LIB.glob("*.py") if p.name != "__init__.py")
    assert not flat, (f"flat modules in {LIB.relative_to(REPO)}: {', '.join(flat)}; put each in "
                      "the package of its concern (formats, geometry, matching, retrieval, "
                      "localization, analysis, infra, ...)")
    assert len(library_modules()) > 50  # the walk found the library


def test_the_library_has_no_import_cycle():
    graph = import_graph()
    # A graph without edges has no cycle either: the walk must see the library's imports
    # (369 edges between 101 modules on 2026-12-25).
    assert sum(len(edges) for edges in graph.values()) > 200
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(
        f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"


def test_the_cycle_finder_sees_function_level_imports(tmp_path):
    """The check above would pass vacuously if imports inside functions were missed."""
    path = tmp_path / "mod.py"
    path.write_text("def f():\n    from .other import g\n")
    assert ("locbench.pkg.other", 2) in imported_names(path, "locbench.pkg.mod")
    assert find_cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": 1}, "b": {}}) is None


def test_nothing_in_the_library_imports_snakemake():
    found = [f"{path.relative_to(REPO)}:{line}: {name}"
             for module, path in library_modules().items()
             for name, line in imported_names(path, module)
             if name == "snakemake" or name.startswith("snakemake.")]
    assert not found, ("the library is plain Python; code that touches Snakemake belongs in "
                       "workflow/lib or the rules: " + "; ".join(found))


def test_tools_import_nothing_from_the_tests():
    # What a tool could import from tests/: the folder itself, its modules and packages.
    test_names = {"tests"} | {p.stem for p in TESTS.glob("*.py")} | {
        p.name for p in TESTS.iterdir() if (p / "__init__.py").is_file()}
    found = []
    for path in sorted(TOOLS.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        module = ".".join(path.relative_to(REPO).with_suffix("").parts)
        for name, line in imported_names(path, module):
            if name.split(".")[0] in test_names:
                found.append(f"{path.relative_to(REPO)}:{line}: {name}")
        for node in ast.walk(ast.parse(source)):
            # sys.path.insert(0, str(REPO / "tests")) and the like.
            if isinstance(node, ast.Constant) and node.value in ("tests", "tests/helpers"):
                found.append(f"{path.relative_to(REPO)}:{node.lineno}: the string {node.value!r}")
    assert not found, ("tools must not depend on the test suite (tests may import tools): "
                       + "; ".join(found))
