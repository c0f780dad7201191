"""The house rules of tools/: every room is a package the wheel lists, and log columns are
read through robot/results.py only (no tools module knows the slot layout)."""
from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out.update(a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom) and n.module:
            out.add(n.module)
            out.update(f"{n.module}.{a.name}" for a in n.names)
    return out


def test_no_tools_module_imports_the_slot_layout():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "tools").rglob("*.py")
                 if "mckibben_biped.robot.layout" in _imports(p)]
    assert offenders == [], offenders


def test_every_package_folder_is_listed_for_the_wheel():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    dirs = {v: k for k, v in cfg["package-dir"].items()}
    found = set()
    for top, pkg in dirs.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top)
            found.add(".".join((pkg,) + rel.parts))
    assert found - listed == set(), sorted(found - listed)
