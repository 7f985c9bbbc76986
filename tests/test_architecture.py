"""The layering of docs/architecture.md, checked on the import statements of the source:
the library (matap/ outside cli.py and commands/, heuristics/, formulations/, learned/) never
imports the harness (matap.bench), and the core (matap/) imports a method package only lazily,
inside a function."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"matap": "matap", "heuristics": "matap.heuristics",
            "formulations": "matap.formulations", "learned": "matap.learned"}


def library_modules():
    for folder, package in PACKAGES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder)
            if folder == "matap" and (rel.parts[0] == "commands" or rel.name == "cli.py"):
                continue
            yield path, package, rel


def imports(path: Path, package: str, rel: Path):
    """(module imported, at module level?) for every import of the file."""
    tree = ast.parse(path.read_text(), str(path))
    top = {id(n) for n in tree.body}
    here = [package, *rel.parent.parts] if rel.parent.parts else [package]
    here = ".".join(here).split(".")
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, id(node) in top
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield mod, id(node) in top
            for a in node.names:  # "from matap import bench"
                yield f"{mod}.{a.name}", id(node) in top


def test_checker_sees_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import os\ndef f():\n    from ..bench import runner\n")
    got = list(imports(f, "matap.heuristics", Path("m.py")))
    assert ("os", True) in got and ("matap.bench", False) in got


def test_library_never_imports_the_harness():
    bad = [(str(p.relative_to(ROOT)), m) for p, pkg, rel in library_modules()
           for m, _ in imports(p, pkg, rel) if m == "matap.bench" or m.startswith("matap.bench.")]
    assert not bad, bad


def test_core_imports_methods_lazily():
    """matap/ (the core) may call a method package, but never at import time: ``import matap``
    stays light and free of solver, torch and harness imports."""
    bad = []
    for p, pkg, rel in library_modules():
        if pkg != "matap":
            continue
        for m, top in imports(p, pkg, rel):
            if top and m.split(".")[:2] in (["matap", "heuristics"], ["matap", "formulations"],
                                            ["matap", "learned"]):
                bad.append((str(rel), m))
    assert not bad, bad


def test_import_matap_is_light():
    import subprocess
    import sys

    code = ("import sys, matap; print(sorted(m for m in ('torch', 'matplotlib', 'ortools', 'pulp', "
            "'matap.bench', 'matap.heuristics', 'matap.formulations', 'matap.learned') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
