"""The dm_control environment's modules (api/env.py, env_physics.py, env_task.py, env_specs.py):
every name they define is importable from mckibben_biped.env, the one the docs name."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _defined(path: Path) -> set[str]:
    """Top-level names a module defines itself: classes, functions, assignments."""
    out = set()
    for n in ast.parse(path.read_text(), str(path)).body:
        if isinstance(n, (ast.ClassDef, ast.FunctionDef)):
            out.add(n.name)
        elif isinstance(n, (ast.Assign, ast.AnnAssign)):
            for t in (n.targets if isinstance(n, ast.Assign) else [n.target]):
                out.update(x.id for x in ast.walk(t) if isinstance(x, ast.Name))
    return out


@pytest.mark.parametrize("module", ["env_physics", "env_task", "env_specs"])
def test_every_name_of_the_split_modules_is_reachable_from_env(module):
    import importlib
    from mckibben_biped import env
    mod = importlib.import_module(f"mckibben_biped.{module}")
    names = _defined(ROOT / "api" / f"{module}.py")
    assert names, module
    missing = sorted(n for n in names if getattr(env, n, None) is not getattr(mod, n))
    assert missing == [], missing
