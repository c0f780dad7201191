"""`mjcf --native` claims its output like every other command
(tools/io/outputs.claim_outputs): an existing output is refused without --force, named by its
flag, a folder given for a file is refused by name, and a failed command leaves nothing behind."""
from __future__ import annotations

from pathlib import Path

from mckibben_biped.tools.cli.main import main


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def refused(capsys, *argv, names=()):
    rc, out, err = cli(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, out, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in names:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


def snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------------------ mjcf --native

def test_mjcf_native_never_replaces_a_file_without_force(capsys, tmp_path):
    out = tmp_path / "mine.xml"
    out.write_text("<mujoco/>  <!-- the user's -->")
    refused(capsys, "mjcf", "--native", out, names=("--native", "--force", out))
    assert out.read_text() == "<mujoco/>  <!-- the user's -->"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.xml"]      # no lock, no temp file


def test_mjcf_native_names_a_folder_target_not_a_temp_file(capsys, tmp_path):
    line = refused(capsys, "mjcf", "--native", tmp_path, names=("--native", "folder"))
    assert ".tmp" not in line
    assert list(tmp_path.iterdir()) == []


def test_mjcf_native_failing_leaves_no_parent_folder(capsys, tmp_path):
    """A bad source model fails after the claim: the parent folders the claim made are gone again."""
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>")
    rc, out, err = cli(capsys, "mjcf", "--native", tmp_path / "a" / "b" / "n.xml", "--model", bad)
    assert rc != 0
    assert not (tmp_path / "a").exists()


def test_mjcf_native_writes_with_force(capsys, tmp_path):
    out = tmp_path / "n.xml"
    out.write_text("old")
    rc, o, err = cli(capsys, "mjcf", "--native", out, "--force")
    assert rc == 0, err
    assert out.read_text().lstrip().startswith("<mujoco")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n.xml"]
