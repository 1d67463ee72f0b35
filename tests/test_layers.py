"""The package's layers: no two modules import each other, however lazily (imports inside functions
and under TYPE_CHECKING count), and learning code never reaches up into evaluation or the CLI."""

from __future__ import annotations

import ast
from pathlib import Path

import legged_fault

ROOT = Path(legged_fault.__file__).parent


def module_imports() -> dict[str, set[str]]:
    """legged_fault module -> the legged_fault modules its source imports anywhere."""
    names = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    edges = {}
    for name, path in names.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found |= {node.module, *(f"{node.module}.{alias.name}" for alias in node.names)}
            elif isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
        edges[name] = {m for m in found if m in names and m != name}
    return edges


def reachable(edges: dict[str, set[str]], start: str) -> set[str]:
    seen, stack = set(), [start]
    while stack:
        for nxt in edges[stack.pop()] - seen:
            seen.add(nxt)
            stack.append(nxt)
    return seen


def test_no_module_imports_itself_through_others():
    edges = module_imports()
    # the package's own __init__ is imported by every submodule; it imports only its data packages
    assert edges["legged_fault"] <= {"legged_fault.resources", "legged_fault.experiments"}
    cycles = sorted({tuple(sorted((a, b))) for a in edges for b in edges[a] if a in reachable(edges, b)})
    assert not cycles, cycles


def test_learning_code_stays_below_evaluation_and_the_cli():
    edges = module_imports()
    for name, imported in edges.items():
        if name.startswith(("legged_fault.runners", "legged_fault.modules", "legged_fault.envs")):
            assert not {m for m in imported if m.startswith(("legged_fault.evaluation", "legged_fault.cli"))}, name
    assert "legged_fault.cli" not in reachable(edges, "legged_fault.train")  # torchrun runs the cli, not train
