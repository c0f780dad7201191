"""A sweep folder resumes only under the code and the input files that made its results
(tools/sweep/manifest.py)."""
from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mckibben_biped.actuators.errors import InputError
from mckibben_biped.tools.cli import main as cli
from mckibben_biped.tools.sweep import engine as E, manifest as M, spec as S


def _fake_results(out, points):
    """Part files as a finished sweep leaves them (one row per point; the values do not matter)."""
    for p in points:
        row = {f.name: None for f in E.SCHEMA}
        row.update(point_id=S.point_id(p), error="")
        E.write_part(out, row)


@pytest.fixture
def folder(tmp_path):
    gait = tmp_path / "g.csv"
    gait.write_text("user gait, version 1\n")
    spec = tmp_path / "s.toml"
    spec.write_text(f'[fixed]\nduration = 0.5\n[[points]]\ngait = "{gait.name}"\n[[points]]\nfibers = 2\n')
    points = S.load_spec(spec)
    out = tmp_path / "out"
    M.claim(out, points)
    _fake_results(out, points)
    return spec, out, points, gait


def test_resume_under_the_same_code_and_inputs_is_accepted(folder):
    spec, out, points, gait = folder
    before = json.loads((out / M.NAME).read_text())
    assert before["inputs"] == {str(gait.resolve()): M._file_hash(str(gait.resolve()))}
    assert M.claim(out, points) == before
    assert len(list((out / "parts").glob("*.parquet"))) == 2


@pytest.mark.parametrize("change, words", [
    ("code", ("package's code", "source key")),
    ("gait", ("input file", "g.csv")),
    ("none", ("no sweep.json", "older version")),
])
def test_resume_under_other_code_or_inputs_is_one_line_exit_2(capsys, folder, change, words):
    spec, out, points, gait = folder
    m = json.loads((out / M.NAME).read_text())
    if change == "code":
        m["source_key"] = "0" * 20
        (out / M.NAME).write_text(json.dumps(m))
    elif change == "gait":
        gait.write_text("user gait, version 2\n")
    else:
        (out / M.NAME).unlink()
    parts = sorted((out / "parts").iterdir())
    assert cli.main(["sweep", str(spec), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "--force" in lines[0], lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert sorted((out / "parts").iterdir()) == parts          # nothing discarded


def test_force_starts_afresh(folder):
    spec, out, points, gait = folder
    gait.write_text("user gait, version 2\n")
    with pytest.raises(InputError):
        M.claim(out, points)
    m = M.claim(out, points, fresh=True)
    assert list((out / "parts").glob("*.parquet")) == []
    assert m["inputs"][str(gait.resolve())] == M._file_hash(str(gait.resolve()))
    assert M.claim(out, points) == m                            # and resumes from here on

