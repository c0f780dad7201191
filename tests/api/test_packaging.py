"""The package installs under one namespace and lives beside packages that own `robot` or `tools`."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_installs_beside_packages_named_robot_and_tools(tmp_path):
    # A target folder that already holds top-level `robot` and `tools` packages (as Robot
    # Framework and many others ship them). Installing the wheel there must not touch them,
    # and the CLI must still run with them first on the path.
    site = tmp_path / "site"
    for name in ("robot", "tools", "gaits", "actuators", "mjcf"):
        (site / name).mkdir(parents=True)
        (site / name / "__init__.py").write_text(f"OWNER = 'other-{name}'\n")
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(ROOT)],
                   check=True, capture_output=True)
    wheel = next(wheels.glob("mckibben_biped-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        tops = {n.split("/")[0] for n in z.namelist()}
        names = z.namelist()
    assert tops == {"mckibben_biped", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}, tops
    # the MJCF, the OpenSim trial and its attribution travel as package data
    assert "mckibben_biped/mjcf/biped.xml" in names
    assert "mckibben_biped/gaits/data/opensim-walk-subject01/subject01_walk_IK.mot" in names
    assert any(n.endswith("licenses/gaits/data/opensim-walk-subject01/README.md") for n in names), names
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--upgrade",
                    "--target", str(site), str(wheel)], check=True, capture_output=True)
    for name in ("robot", "tools", "gaits", "actuators", "mjcf"):
        assert (site / name / "__init__.py").read_text() == f"OWNER = 'other-{name}'\n"
    env = dict(os.environ, PYTHONPATH=str(site))
    code = ("import robot, tools, mckibben_biped.tools.cli.main as cli, mckibben_biped.robot.run as run;"
            "assert robot.OWNER == 'other-robot' and tools.OWNER == 'other-tools';"
            "assert 'site' in run.__file__;"
            "import sys; sys.exit(cli.main(['dyno', 'spring']))")
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "efficiency" in r.stdout.lower()



def test_every_folder_holding_package_data_is_a_listed_package():
    """setuptools treats every folder as a package: one holding package data must be in
    `packages` (else the build warns that it would be ignored, BuildBackendWarning). A data file's
    package is its folder's longest leading run of identifier names, as Python would import it."""
    import tomllib
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed, dirs = set(cfg["packages"]), cfg["package-dir"]
    checked = 0
    for pkg, pats in cfg["package-data"].items():
        top = max((k for k in dirs if pkg == k or pkg.startswith(k + ".")), key=len)
        folder = ROOT / dirs[top] / Path(*pkg[len(top):].split(".")[1:])
        for f in (f for pat in pats for f in folder.glob(pat) if f.is_file()):
            parts = f.parent.relative_to(ROOT / dirs[top]).parts
            lead = []
            for part in parts:
                if not part.isidentifier():
                    break
                lead.append(part)
            assert ".".join([top] + lead) in listed, (f, pkg)
            checked += 1
    assert checked >= 7   # the MJCF, the OpenSim trial and the measured dyno map at least
