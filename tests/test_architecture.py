"""The import rules of docs/architecture.md, read from the source with `ast` (nothing is imported):
the world (tasks/) never imports the learner (auxdistill/), the learner sees the world only
through the contract modules (but for its named doors), and no module imports itself back at import time."""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, Iterator, List, Set, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("auxdistill", "tasks")
CONTRACT = {"tasks.api", "tasks.catalog"}

# The learner's doors to the world's own envs: the env factory builds them, the benchmarks time them,
# the oracle command runs the world's scripted controllers. Every other auxdistill module, a new one
# included, may import from tasks/ only the contract.
WORLD_DOORS = ("auxdistill.envs.factory", "auxdistill.bench", "auxdistill.oracle")

# Imports of the learning core that break the rule today. This list must shrink to empty: remove an
# entry with the import it names, never add one.
KNOWN_CORE_VIOLATIONS: Set[Tuple[str, str]] = set()


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> Dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = modules()


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if path.name != "__init__.py":
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(module: str, top_level_only: bool = False) -> Iterator[str]:
    """In-tree modules `module` imports: `from a import b` names a.b where b is a module, else a.
    top_level_only: only the imports that run when the module is imported (not those inside
    functions, nor under `if TYPE_CHECKING:`)."""
    path = MODULES[module]
    return imports_in(module, path, path.read_text(), top_level_only)


def imports_in(module: str, path: Path, source: str, top_level_only: bool = False) -> Iterator[str]:
    tree = ast.parse(source, filename=str(path))
    nodes: List[ast.AST] = []

    def visit(body, inside_function=False):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                if not top_level_only:
                    visit(node.body, True)
                continue
            if isinstance(node, ast.If) and top_level_only and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                nodes.append(node)
            for field in ("body", "orelse", "finalbody", "handlers"):
                visit(getattr(node, field, []) or [], inside_function)

    visit(tree.body)
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            base = _resolve(module, path, node)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        for target in targets:
            while target and target not in MODULES:  # `import a.b.c` of a name inside a.b
                target = target.rpartition(".")[0]
            if target and target.split(".")[0] in PACKAGES:
                yield target


def is_core(module: str) -> bool:
    """An auxdistill module that is not one of the world's doors."""
    return module.startswith("auxdistill.") and not any(
        module == m or module.startswith(m + ".") for m in WORLD_DOORS)


def test_the_world_never_imports_the_learner():
    bad = sorted((m, t) for m in MODULES if m.split(".")[0] == "tasks" for t in imports(m)
                 if t.split(".")[0] == "auxdistill")
    assert not bad, f"tasks/ imports auxdistill/: {bad}"


def test_the_learning_core_sees_the_world_only_through_the_contract():
    found = {(m, t) for m in MODULES if is_core(m) for t in imports(m)
             if t.split(".")[0] == "tasks" and t != "tasks" and t not in CONTRACT}
    new = sorted(found - KNOWN_CORE_VIOLATIONS)
    assert not new, (f"the learning core imports the world beyond {sorted(CONTRACT)}: {new} "
                     f"(move what it needs into the contract)")
    gone = sorted(KNOWN_CORE_VIOLATIONS - found)
    assert not gone, f"fixed, so remove them from KNOWN_CORE_VIOLATIONS: {gone}"


def test_the_core_list_names_real_modules():
    for name in WORLD_DOORS:
        assert name in MODULES, f"WORLD_DOORS names {name}, which is not a module"
    assert {"auxdistill.algorithm", "auxdistill.storage", "auxdistill.model", "auxdistill.runner"} <= {
        m for m in MODULES if is_core(m)}


def test_no_import_cycles():
    graph = {m: {t for t in imports(m, top_level_only=True)
                 if t != m and not m.startswith(t + ".")}  # a package's own __init__ is not a cycle
             for m in MODULES}
    cycles, state = [], {}

    def walk(m, stack):
        state[m] = "open"
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                walk(t, stack)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            walk(m, [])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("source,expected", [
    ("from tasks import api\n", {"tasks.api"}),
    ("from tasks.observations import STATE_DIM\n", {"tasks.observations"}),
    ("import tasks.world_envs  # noqa\n", {"tasks.world_envs"}),
    ("from ..tables import layouts\n", {"auxdistill.tables.layouts"}),
    ("def f():\n    from tasks import layout\n", {"tasks.layout"}),
])
def test_the_reader_finds_every_import_form(source, expected):
    path = ROOT / "auxdistill" / "bench" / "probe.py"
    assert set(imports_in("auxdistill.bench.probe", path, source)) == expected
    top = set(imports_in("auxdistill.bench.probe", path, source, top_level_only=True))
    assert top == (set() if source.startswith("def") else expected)
