"""Bad gait files and MJCFs give one clear line and exit status 2."""
import numpy as np
import pytest

from mckibben_biped.gaits import JOINTS
from mckibben_biped.robot.model import default_model_path
from mckibben_biped.tools.cli.main import main


def _gait_csv(path, q=None, t=None):
    t = np.linspace(0, 1, 50) if t is None else t
    q = 0.2 * np.sin(2 * np.pi * t)[:, None] * np.ones((1, 6)) + 0.3 if q is None else q
    lines = ["time_s," + ",".join(JOINTS)] + [",".join(str(v) for v in (ti, *row)) for ti, row in zip(t, q)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for n in needles:
        assert n in err[0], (n, err[0])
    assert "Traceback" not in err[0]


def test_nan_in_gait(tmp_path, capsys):
    q = 0.3 + np.zeros((50, 6))
    q[7, 2] = np.nan
    f = _gait_csv(tmp_path / "nan.csv", q=q)
    assert main(["walk", "--gait", str(f), "--duration", "0.5"]) == 2
    _one_line_error(capsys, "nan.csv", "NaN")


def test_missing_joint(tmp_path, capsys):
    f = tmp_path / "missing.csv"
    f.write_text("time_s,hip_r,knee_r\n0,0,0\n0.5,0.1,0.2\n1,0,0\n1.5,0,0\n")
    assert main(["walk", "--gait", str(f), "--duration", "0.5"]) == 2
    _one_line_error(capsys, "missing.csv", "ankle_r")


def test_non_monotonic_time(tmp_path, capsys):
    t = np.linspace(0, 1, 50)
    t[10] = t[8]
    f = _gait_csv(tmp_path / "time.csv", t=t)
    assert main(["walk", "--gait", str(f), "--duration", "0.5"]) == 2
    _one_line_error(capsys, "time.csv", "time_s")


def test_degrees_for_radians(tmp_path, capsys):
    t = np.linspace(0, 1, 50)
    q = 40 * np.sin(2 * np.pi * t)[:, None] * np.ones((1, 6))
    f = _gait_csv(tmp_path / "deg.csv", q=q, t=t)
    assert main(["walk", "--gait", str(f), "--duration", "0.5"]) == 2
    _one_line_error(capsys, "deg.csv", "degrees")


def test_unknown_gait_name(capsys):
    assert main(["walk", "--gait", "moonwalk", "--duration", "0.5"]) == 2
    _one_line_error(capsys, "moonwalk", "walk-slow")


@pytest.mark.parametrize("old, new, needle", [
    ('name="knee_l" type="hinge"', 'name="knee_x" type="hinge"', "knee_l"),
    ('<fixed name="ankle_r_extensor">', '<fixed name="ankle_r_ext">', "ankle_r_extensor"),
])
def test_mjcf_without_expected_elements(tmp_path, capsys, old, new, needle):
    xml = default_model_path().read_text()
    assert old in xml
    bad = tmp_path / "bad.xml"
    bad.write_text(xml.replace(old, new).replace(f'tendon="{needle}"', f'tendon="{new.split(chr(34))[1]}"'
                                                  if "fixed" in old else f'tendon="{needle}"'))
    assert main(["walk", "--model", str(bad), "--duration", "0.5"]) == 2
    _one_line_error(capsys, "bad.xml", needle)


def test_bad_numbers(capsys):
    assert main(["walk", "--fibers", "0", "--duration", "0.5"]) == 2
    _one_line_error(capsys, "--fibers", "[1, 16]")
    assert main(["walk", "--supply-psi", "900", "--duration", "0.5"]) == 2
    _one_line_error(capsys, "--supply-psi", "400")
