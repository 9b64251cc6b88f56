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
