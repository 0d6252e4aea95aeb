"""The package's structure, read from its source: imports flow one way (no cycle), no
module reaches into another's private names, and no module outgrows one job.

Imports are read with :mod:`ast`, so the check needs nothing installed and sees imports
inside function bodies too (those are the ones that hide cycles).  Imports under
``if TYPE_CHECKING:`` are left out: they never run.  Importing ``irl_bench.a.b`` also
runs the package ``irl_bench.a``'s ``__init__``, so such an import counts as an edge to
that package too (unless the importer lives inside it, where the package is already
initialised first).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "irl_bench"
MAX_MODULE_LINES = 600


def module_files(package: Path = PACKAGE) -> dict[str, Path]:
    """``{"irl_bench.demos.table": path, "irl_bench.demos": .../__init__.py, ...}``."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(inner) for inner in ast.walk(node))
    return skip


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> Iterator[tuple[str, str]]:
    """``(module, imported name or "")`` for every run-time import of ``irl_bench`` code
    in one module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_nodes(tree)
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ""
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base if is_package else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            for alias in node.names:
                submodule = f"{module}.{alias.name}"
                if submodule in modules:
                    yield submodule, ""
                else:
                    yield module, alias.name


def _owner(module: str, modules: dict[str, Path]) -> str | None:
    while module and module not in modules:
        module = module.rpartition(".")[0]
    return module or None


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the ``irl_bench`` modules (and package ``__init__`` files) it runs."""
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for module, _ in imports_of(name, path, modules):
            target = _owner(module, modules)
            if target is None or not target.startswith("irl_bench"):
                continue
            # the target itself, and every package above it that the importer is not in
            chain = [target]
            parent = target.rpartition(".")[0]
            while parent.count(".") >= 1:
                chain.append(parent)
                parent = parent.rpartition(".")[0]
            for node in chain:
                if node != name and not name.startswith(node + "."):
                    graph[name].add(node)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph.get(node, ())):
            if succ not in graph:
                continue
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def private_imports(modules: dict[str, Path]) -> list[str]:
    """``importer: module._name`` for every private name taken from another module."""
    found = []
    for name, path in modules.items():
        for module, imported in imports_of(name, path, modules):
            owner = _owner(module, modules)
            if owner is None or owner == name or not imported:
                continue
            if imported.startswith("_") and not imported.startswith("__"):
                found.append(f"{name}: {module}.{imported}")
    return found


def test_cycle_finder_sees_a_cycle(tmp_path: Path) -> None:
    """The checks below can fail: a two-module cycle through a function-body import, a
    cycle through a package ``__init__``, and a private import, all found."""
    pkg = tmp_path / "irl_bench"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from irl_bench import b\n")
    (pkg / "b.py").write_text("from irl_bench.a import f\nfrom irl_bench.c import _hidden\n")
    (pkg / "c.py").write_text("from irl_bench.sub.leaf import x\n_hidden = 1\n")
    (pkg / "sub" / "__init__.py").write_text("from irl_bench.sub.user import y\n")
    (pkg / "sub" / "leaf.py").write_text("x = 1\n")
    (pkg / "sub" / "user.py").write_text("from irl_bench.c import _hidden as y\n")
    modules = module_files(pkg)
    found = cycles(import_graph(modules))
    assert ["irl_bench.a", "irl_bench.b"] in found
    assert ["irl_bench.c", "irl_bench.sub", "irl_bench.sub.user"] in found
    assert "irl_bench.b: irl_bench.c._hidden" in private_imports(modules)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_no_import_cycle() -> None:
    found = cycles(import_graph(module_files()))
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_no_private_name_crosses_a_module() -> None:
    found = private_imports(module_files())
    assert not found, "private names imported from another module: " + ", ".join(found)


def test_no_module_over_600_lines() -> None:
    sizes = {
        name: len(path.read_text(encoding="utf-8").splitlines())
        for name, path in module_files().items()
    }
    large = {name: lines for name, lines in sizes.items() if lines > MAX_MODULE_LINES}
    assert not large, f"modules over {MAX_MODULE_LINES} lines: {large}"
