"""The learner sees the world only through the contract (tasks/api.py, tasks/catalog.py); the
modules that build or drive the world's own envs are the named doors."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "auxdistill"
CONTRACT = {"tasks", "tasks.api", "tasks.catalog"}
# The env factory builds the world's envs, the benchmarks time them, the oracle CLI runs the
# world's scripted controllers.
DOORS = {"envs/factory.py", "bench/app.py", "bench/measure.py", "oracle.py"}


def _world_imports(path: Path) -> set:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found |= {n for n in names if n == "tasks" or n.startswith("tasks.")}
    return found


def test_the_learner_reaches_the_world_only_through_the_contract():
    outside = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel not in DOORS:
            beyond = _world_imports(path) - CONTRACT
            if beyond:
                outside[rel] = sorted(beyond)
    assert not outside, f"auxdistill modules importing the world past tasks/api.py and tasks/catalog.py: {outside}"


def test_the_doors_exist():
    assert all((PACKAGE / rel).is_file() for rel in DOORS)
