"""The house rules of tools/ and api/: every room is a package the wheel lists, and no module
outside robot/ knows the slot layout (log columns are read through robot/results.py, the
environment's buffers through robot/env_step.py)."""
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


def _layout_importers(top: str) -> list[str]:
    """Modules under `top` that import robot/layout.py (either spelling of the import)."""
    return [str(p.relative_to(ROOT)) for p in (ROOT / top).rglob("*.py")
            if "mckibben_biped.robot.layout" in _imports(p)]


def test_no_tools_module_imports_the_slot_layout():
    assert (ROOT / "tools" / "cli").is_dir()   # the walk below covers the rooms
    assert _layout_importers("tools") == []


def test_no_api_module_imports_the_slot_layout():
    """The package's public modules (api/: the Python API, the dm_control environment and its
    bench) reach the step's buffers through robot/ functions (robot/env_step.py), never by slot."""
    assert (ROOT / "api" / "env.py").is_file()
    assert _layout_importers("api") == []


def test_the_guard_sees_a_layout_import(tmp_path):
    """The guard's own check: both import spellings of the layout are caught."""
    for src in ("from mckibben_biped.robot import layout as L\n", "import mckibben_biped.robot.layout\n",
                "from mckibben_biped.robot.layout import T_FF\n"):
        f = tmp_path / "m.py"
        f.write_text(src)
        assert "mckibben_biped.robot.layout" in _imports(f), src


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
