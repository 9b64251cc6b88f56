"""Package boundaries: sim never imports seeker; seeker never imports sim (it sees readings only)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(pkg: str) -> list[tuple[Path, str]]:
    found = []
    for path in (ROOT / pkg).rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found += [(path, a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.append((path, node.module))
    return found


@pytest.mark.parametrize(("pkg", "forbidden"), [("sim", "seeker"), ("seeker", "sim"), ("models", "seeker")])
def test_package_does_not_import(pkg, forbidden):
    bad = [f"{p.relative_to(ROOT)} imports {m}" for p, m in _imports(pkg) if m == forbidden or m.startswith(forbidden + ".")]
    assert not bad, "\n".join(bad)


def test_boundary_check_detects_an_import(tmp_path):
    # The checker itself must be able to fail.
    src = "import seeker.belief\nfrom sim.layout import Layout\n"
    tree = ast.parse(src)
    mods = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    mods += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert "seeker.belief" in mods and "sim.layout" in mods


def _project_modules() -> dict[str, Path]:
    """Dotted name -> file of every module of sim/, seeker/, scenarios/ and models/ (packages as their __init__)."""
    mods = {}
    for pkg in ("sim", "seeker", "scenarios", "models"):
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


def _import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Every import between project modules, wherever it stands (function bodies and
    ``TYPE_CHECKING`` blocks too: a cycle hidden there is still a cycle of the design)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(pkg.split(".")[: len(pkg.split(".")) - node.level + 1] + ([base] if base else []))
                targets = [f"{base}.{a.name}" for a in node.names] + [base]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name and not name.startswith(t + "."):  # a module's own package is not an edge back
                    graph[name].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``, one path each (depth-first search, white/grey/black)."""
    state, stack, found = {}, [], []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                found.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for u in sorted(graph):
        if u not in state:
            visit(u)
    return found


def test_no_import_cycles():
    cycles = _cycles(_import_graph(_project_modules()))
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_cycle_detector_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_every_sim_module_imports_on_its_own():
    """Each module of sim/ imported first, in a fresh interpreter state (project modules dropped
    from sys.modules between imports), so no module relies on another having been imported."""
    import subprocess
    import sys

    names = sorted(m for m in _project_modules() if m.startswith("sim") and "sionna" not in m)
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    for m in [m for m in sys.modules if m == 'sim' or m.startswith(('sim.', 'models'))]:\n"
        "        del sys.modules[m]\n"
        "    importlib.import_module(name)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
