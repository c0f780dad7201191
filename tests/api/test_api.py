"""The Python API: the README's example runs as written and prints what the README says."""
from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mckibben_biped
from mckibben_biped import RunConfig, compare, walk

ROOT = Path(__file__).resolve().parents[2]


def _readme_example():
    text = (ROOT / "README.md").read_text()
    sec = text[text.index("## Python API"):]
    code = re.search(r"```python\n(.*?)```", sec, re.S).group(1)
    printed = re.search(r"prints[^\n]*\n\n```\n(.*?)```", sec, re.S).group(1)
    return code, printed


def _numbers(s):
    return [float(x) for x in re.findall(r"-?\d+\.?\d*", s)]


def test_readme_example_runs_as_written():
    """The block is run as it stands; what it prints must match the README's figures to the
    printed precision (plus one unit in the last digit): the figures come from this code."""
    code, printed = _readme_example()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    got, want = out.getvalue().splitlines(), printed.strip().splitlines()
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert re.sub(r"-?\d+\.?\d*", "#", g) == re.sub(r"-?\d+\.?\d*", "#", w), (g, w)
        for a, b, tok in zip(_numbers(g), _numbers(w), re.findall(r"-?\d+\.?\d*", w)):
            last = 10.0 ** -len(tok.split(".")[1]) if "." in tok else 1.0
            assert abs(a - b) <= last * 1.01, f"README says {w!r}, the code prints {g!r}"


def test_walk_result_reads_by_name():
    res = walk(RunConfig(gait="walk", actuation="single", duration_s=1.0))
    assert res.summary["actuation"] == "single" and res.summary["fibers"] == 1
    assert res.time.shape == res.series("knee_r.angle_rad").shape == (1000,)
    assert np.allclose(np.diff(res.time), 1e-3)
    assert "knee_r.flexor.pressure_Pa" in res.columns
    with pytest.raises(mckibben_biped.InputError, match="knee_r.angle_rad"):
        res.series("knee_r.angle")   # the message suggests the right name
    again = walk(gait="walk", actuation="single", duration_s=1.0)   # keyword form, same run
    assert again.summary["supply_J"] == res.summary["supply_J"]
    with pytest.raises(mckibben_biped.InputError, match="RunConfig field"):
        walk(duration=1.0)


def test_compare_result():
    cmp = compare(duration_s=1.0)
    assert set(cmp.runs) == {"cylinder", "cylinder_independent", "single", "bundle"}
    assert cmp["bundle"].summary["supply_J"] == cmp.summary["schemes"]["bundle"]["supply_J"]
    assert cmp.summary["format_version"] == 2


def test_public_functions_document_their_units():
    for f in (walk, compare, RunConfig, mckibben_biped.WalkResult.series):
        doc = f.__doc__ or ""
        assert "Parameters" in doc and "----------" in doc, f
    assert "psi" in RunConfig.__doc__ and "duration_s" in RunConfig.__doc__ and ", s" in RunConfig.__doc__


def test_importing_actuators_does_not_load_mujoco():
    code = "import sys, mckibben_biped.actuators.fiber; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr


def test_version_flag(capsys):
    from mckibben_biped.tools.cli.main import main
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"mckibben-biped {mckibben_biped.__version__}"


def test_example_script_runs(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "walk_and_compare.py"), str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "bundle saves" in p.stdout and (tmp_path / "o" / "bundle_run" / "summary.json").is_file()
    assert (tmp_path / "o" / "bundle.rrd").stat().st_size > 0
