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


def _snapshot(out):
    """Every file of the folder and its bytes (the lock a command holds while it runs is gone after)."""
    return {str(f.relative_to(out)): f.read_bytes() for f in sorted(out.rglob("*")) if f.is_file()}


@pytest.mark.parametrize("force", [False, True])
@pytest.mark.parametrize("change, words", [
    ("code", ("package's code", "source key")),
    ("data", ("data files", "package_data_key")),
    ("gait", ("input file", "g.csv")),
    ("none", ("no sweep.json", "older version")),
    ("garbled", ("sweep.json", "cannot be read")),
])
def test_resume_under_other_code_or_inputs_is_one_line_exit_2(capsys, folder, change, words, force):
    """Refused with or without --force, and the folder is left byte for byte as it was."""
    spec, out, points, gait = folder
    E.consolidate(out, points)                       # a finished sweep: results.parquet too
    m = json.loads((out / M.NAME).read_text())
    if change in ("code", "data"):
        m["source_key" if change == "code" else "package_data_key"] = "0" * 20
        (out / M.NAME).write_text(json.dumps(m))
    elif change == "gait":
        gait.write_text("user gait, version 2\n")
    elif change == "none":
        (out / M.NAME).unlink()
    else:
        (out / M.NAME).write_text("{not json")
    before = _snapshot(out)
    assert "results.parquet" in before and len([k for k in before if k.startswith("parts")]) == 2
    argv = ["sweep", str(spec), "--out", str(out)] + (["--force"] if force else [])
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0], lines
    for w in words + ("another --out", "move or delete"):
        assert w in lines[0], (w, lines[0])
    assert _snapshot(out) == before                  # nothing discarded, nothing rewritten


def test_results_only_folder_without_manifest_is_refused_under_force(capsys, folder):
    """A folder left with its results.parquet only (parts/ gone) and no manifest."""
    spec, out, points, gait = folder
    E.consolidate(out, points)
    for f in (out / "parts").iterdir():
        f.unlink()
    (out / "parts").rmdir()
    (out / M.NAME).unlink()
    before = _snapshot(out)
    assert cli.main(["sweep", str(spec), "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "older version" in err and str(out) in err
    assert _snapshot(out) == before and not (out / "parts").exists()


def test_claim_refuses_and_changes_nothing_then_accepts_a_new_folder(folder, tmp_path):
    spec, out, points, gait = folder
    gait.write_text("user gait, version 2\n")
    before = _snapshot(out)
    with pytest.raises(InputError) as e:
        M.claim(out, points)
    assert str(gait.resolve()) in str(e.value)
    assert _snapshot(out) == before
    fresh = tmp_path / "out2"                        # what the message says to do
    m = M.claim(fresh, points)
    assert m["inputs"][str(gait.resolve())] == M._file_hash(str(gait.resolve()))
    assert M.claim(fresh, points) == m


def test_package_data_key_sees_files_of_a_package_installed_below_a_hidden_folder(tmp_path, monkeypatch):
    """e.g. ~/.local/lib/python3.11/site-packages: only folders inside the package are skipped as hidden."""
    from mckibben_biped.actuators import jit_cache
    root = tmp_path / ".local" / "site-packages" / "mckibben_biped"
    (root / "mjcf").mkdir(parents=True)
    (root / ".cache").mkdir()
    model = root / "mjcf" / "biped.xml"
    model.write_text("<mujoco/>")
    monkeypatch.setattr(jit_cache, "source_roots", lambda: [root])
    k0 = M.package_data_key()
    (root / ".cache" / "x.bin").write_bytes(b"scratch")    # hidden inside the package: ignored
    assert M.package_data_key() == k0
    model.write_text("<mujoco model='edited'/>")
    assert M.package_data_key() != k0


def test_every_manifest_key_is_documented(folder):
    """docs/formats.md's sweep.json table names every key the sweep writes."""
    import re
    from pathlib import Path
    spec, out, points, gait = folder
    doc = (Path(__file__).resolve().parents[3] / "docs" / "formats.md").read_text()
    section = doc[doc.index("## `sweep.json`"):]
    section = section[:section.index("\n## ", 1)]
    names = set(re.findall(r"^\| `([^`]+)` \|", section, re.M))
    keys = json.loads((out / M.NAME).read_text())
    assert set(keys) == names, (sorted(keys), sorted(names))
