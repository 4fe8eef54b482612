"""The package's layout is its architecture: stages import only earlier stages, and nothing cycles.

Every ``import`` in ``certify/`` (module level and inside functions alike) is read from the source
with ``ast``; an import of ``certify.<stage>...`` from a module of another stage must point to an
earlier stage of the pipeline (docs/architecture.md), and the module graph has no cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "certify"

STAGES = ("version", "errors", "sos", "model", "analysis", "synthesis", "gamma", "validation", "certificate",
          "report", "pipeline", "api", "cli", "__init__", "__main__")
"""The pipeline's order: a module may import its own stage and the stages before it, never after."""

MAX_MODULE_LINES = 650
MAX_FUNCTION_LINES = 80


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def stage(module: str) -> str:
    parts = module.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def resolve(name: str, known: dict[str, Path]) -> str:
    """The certify module an import names (``from certify.sos import verify`` -> certify.sos)."""
    while name not in known and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def _type_only(tree: ast.Module) -> set[int]:
    """ids of the import nodes inside ``if TYPE_CHECKING:`` blocks (annotations only, not run)."""
    nodes: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            nodes |= {id(sub) for stmt in node.body for sub in ast.walk(stmt)}
    return nodes


def imports_of(module: str, path: Path, known: dict[str, Path], *, runtime_only: bool = False) -> set[str]:
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    skip = _type_only(tree) if runtime_only else set()
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            # "from certify.x import y" may name the submodule certify.x.y
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        found |= {resolve(n, known) for n in names if n == "certify" or n.startswith("certify.")}
    found.discard(module)
    return found


def graph(*, runtime_only: bool = False) -> dict[str, set[str]]:
    """module -> the certify modules it imports (type-only imports left out with ``runtime_only``)."""
    known = modules()
    return {m: imports_of(m, p, known, runtime_only=runtime_only) for m, p in known.items()}


def test_every_module_belongs_to_a_stage():
    unknown = sorted(m for m in modules() if stage(m) not in STAGES)
    assert not unknown, f"modules outside the pipeline's stages (add the stage to STAGES and docs/architecture.md): {unknown}"


def test_imports_follow_the_pipeline():
    backwards = []
    for module, targets in graph().items():
        for target in targets:
            if STAGES.index(stage(target)) > STAGES.index(stage(module)):
                backwards.append(f"{module} -> {target}")
    assert not backwards, "imports against the pipeline's flow:\n" + "\n".join(sorted(backwards))


def test_no_import_cycles():
    edges = graph(runtime_only=True)
    cycles: list[list[str]] = []
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 1:
                cycles.append(path[path.index(target):] + [target] if target in path else [node, target])
            elif not state.get(target):
                visit(target, [*path, target])
        state[node] = 2

    for node in sorted(edges):
        if not state.get(node):
            visit(node, [node])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_sos_engine_knows_nothing_of_cbfs():
    outside = sorted(f"{m} -> {t}" for m, ts in graph().items() if stage(m) == "sos"
                     for t in ts if stage(t) not in ("sos", "errors"))
    assert not outside, f"certify.sos must import only itself and certify.errors: {outside}"


def test_modules_are_small():
    long = sorted(f"{m}: {len(p.read_text().splitlines())} lines" for m, p in modules().items()
                  if len(p.read_text().splitlines()) > MAX_MODULE_LINES)
    assert not long, f"modules over {MAX_MODULE_LINES} lines (two ideas share a room): {long}"


def test_long_functions_say_why():
    unexplained = []
    for module, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                doc = ast.get_docstring(node) or ""
                if length > MAX_FUNCTION_LINES and "Long because" not in doc:
                    unexplained.append(f"{module}.{node.name}: {length} lines")
    assert not unexplained, ("functions over ~80 lines without a 'Long because ...' reason in the docstring:\n"
                             + "\n".join(sorted(unexplained)))


@pytest.mark.parametrize("name", [s for s in STAGES if (PACKAGE / s).is_dir()])
def test_each_stage_says_what_it_takes_and_gives(name):
    doc = ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text())) or ""
    assert "Takes" in doc and "gives" in doc.lower(), f"certify/{name}/__init__.py must say what the stage takes and gives"
