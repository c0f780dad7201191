"""`mjcf --native` and `fiber fit|plots|synth` claim their outputs like every other command
(tools/io/outputs.claim_outputs): an existing output is refused without --force, named by its
flag, a folder given for a file is refused by name, and a failed command leaves nothing behind."""
from __future__ import annotations

from cli_calls import cli, refused, snapshot  # noqa: E402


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


# ------------------------------------------------------------------------------ fiber

def test_fiber_synth_never_replaces_a_users_csvs(capsys, tmp_path):
    d = tmp_path / "tests"
    d.mkdir()
    (d / "isobaric_45psi.csv").write_text("the user's own measurements\n")   # a name synth writes
    before = snapshot(d)
    refused(capsys, "fiber", "synth", d, names=("OUTDIR", "isobaric_45psi.csv", "--force"))
    assert snapshot(d) == before


def test_fiber_plots_keeps_other_files_and_names_a_file_target(capsys, tmp_path):
    d = tmp_path / "figs"
    d.mkdir()
    (d / "fig4_blocked_free.png").write_bytes(b"mine")
    refused(capsys, "fiber", "plots", "--out", d, names=("--out", "fig4_blocked_free.png"))
    assert (d / "fig4_blocked_free.png").read_bytes() == b"mine"
    afile = tmp_path / "afile"
    afile.write_text("x")
    refused(capsys, "fiber", "plots", "--out", afile, names=("--out", "afile", "folder path"))
    refused(capsys, "fiber", "synth", afile, names=("OUTDIR", "afile", "folder path"))
    assert afile.read_text() == "x"


def test_fiber_fit_failing_leaves_no_plots_folder(capsys, tmp_path):
    """A TESTS folder that fails to load after the claim: the --plots folder it made is gone again."""
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "specimen.json").write_text('{"l0_m": 0.2}')      # no tests in it
    refused(capsys, "fiber", "fit", empty, "--plots", tmp_path / "p", "--json", tmp_path / "j" / "f.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]
