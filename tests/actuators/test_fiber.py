"""Fiber physics: each equation against a hand-computed case, and the bad-input errors."""
import math

import numpy as np
import pytest

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import Fiber, FiberParams, validate_fiber
from mckibben_biped.actuators.params import PolyFit
from mckibben_biped.actuators.units import PSI_PA, in_to_m, lbf_to_N, psi_to_Pa

A0 = math.radians(25.0)


def test_ideal_force_hand_case():
    # a = 3/tan^2(25 deg) = 3/0.217443 = 13.7967, b = 1/sin^2(25 deg) = 5.5989 (by hand, 4 digits)
    a, b = K.fiber_ab(A0)
    assert a == pytest.approx(13.7967, abs=1e-3)
    assert b == pytest.approx(5.5989, abs=1e-3)
    # F = pi (0.01)^2 1e6 [a 0.81 - b] at eps = 0.1
    expected = math.pi * 1e-4 * 1e6 * (13.79673 * 0.81 - 5.59891)
    assert K.ideal_force(1e6, 0.1, 0.01, A0) == pytest.approx(expected, rel=1e-5)


def test_ideal_free_strain_hand_case():
    # 1 - 1/(sqrt(3) cos 25 deg) = 1 - 1/(1.73205 * 0.906308) = 0.362964
    assert K.ideal_free_strain(A0) == pytest.approx(0.362964, abs=1e-5)
    assert K.ideal_force(1e6, K.ideal_free_strain(A0) + 1e-9, 0.01, A0) == 0.0


def test_volume_rest_and_virtual_work():
    r0, l0 = 0.0115, 0.39
    assert K.volume(0.0, r0, l0, A0) == pytest.approx(math.pi * r0 ** 2 * l0, rel=1e-14)
    p = 2e6
    for eps in (0.0, 0.05, 0.15, 0.3):
        h = 1e-7
        # F = -P dV/dl with l = l0 (1 - eps): dV/dl = -(dV/deps)/l0, central difference
        dv_deps = (K.volume(eps + h, r0, l0, A0) - K.volume(eps - h, r0, l0, A0)) / (2 * h)
        assert K.ideal_force(p, eps, r0, A0) == pytest.approx(p * dv_deps / l0, rel=1e-6)
        assert K.dvolume_deps(eps, r0, l0, A0) == pytest.approx(dv_deps, rel=1e-6)


def test_tuned_endpoints():
    f = Fiber(FiberParams())
    for psi in (20.0, 100.0, 300.0):
        p = psi_to_Pa(psi)
        assert float(f.force(p, 0.0)) == pytest.approx(float(f.blocked_force(p)), rel=1e-12)
        assert float(f.force(p, float(f.free_strain(p)))) == 0.0
        assert float(f.force(p, float(f.free_strain(p)) * 0.999)) > 0.0


def test_paper_figures_of_the_equivalent_muscle():
    f = Fiber(FiberParams())
    p = psi_to_Pa(100.0)
    assert float(f.force(p, 0.0)) == pytest.approx(lbf_to_N(450.0), rel=1e-9)
    assert float(f.free_strain(p)) * f.p.l0_m == pytest.approx(in_to_m(4.3), rel=1e-9)


def test_no_tension_at_zero_pressure_and_never_compression():
    f = Fiber(FiberParams())
    eps = np.linspace(-0.05, 0.5, 50)
    assert np.all(f.force(0.0, eps) == 0.0)
    assert np.all(f.force(-1e5 * 0, eps) >= 0.0)
    assert np.all(f.force(psi_to_Pa(200), eps) >= 0.0)
    assert K.tuned_force(-1e5, 0.1, 0.01, A0, f.fcoef, f.ecoef) == 0.0


def test_tuned_never_beats_ideal():
    f = Fiber(FiberParams())
    for p in np.linspace(psi_to_Pa(5), psi_to_Pa(400), 9):
        for eps in np.linspace(0, 0.35, 15):
            assert K.tuned_force(p, eps, f.p.r0_m, A0, f.fcoef, f.ecoef) <= K.ideal_force(p, eps, f.p.r0_m, A0) + 1e-9


def test_pressure_inversion_round_trip():
    f = Fiber(FiberParams())
    for force in (5.0, 300.0, 1500.0):
        p = K.pressure_for_force(force, 0.1, f.p.r0_m, A0, f.fcoef, f.ecoef, psi_to_Pa(400))
        assert K.tuned_force(p, 0.1, f.p.r0_m, A0, f.fcoef, f.ecoef) == pytest.approx(force, rel=1e-10)


def test_units_round_trip():
    assert PSI_PA == pytest.approx(6894.757, abs=1e-3)
    assert psi_to_Pa(1.0) / 6894.757293168361 == pytest.approx(1.0)


@pytest.mark.parametrize("kw, field", [
    (dict(alpha0_deg=54.8), "alpha0_deg"),
    (dict(alpha0_deg=60.0), "alpha0_deg"),
    (dict(r0_m=0.0), "r0_m"),
    (dict(r0_m=-0.01), "r0_m"),
    (dict(l0_m=0.0), "l0_m"),
    (dict(r0_m=float("nan")), "r0_m"),
    (dict(blocked_force_fit=PolyFit((-500.0, 2.9e-3))), "blocked_force_fit"),
    (dict(free_strain_fit=PolyFit((-0.1, 1e-8))), "free_strain_fit"),
    (dict(blocked_force_fit=PolyFit((0.0, 1.0))), "blocked_force_fit"),   # beats virtual work
])
def test_bad_fiber_parameters(kw, field):
    with pytest.raises(InputError) as e:
        validate_fiber(FiberParams(**kw), "rig.json")
    assert field in str(e.value) and "rig.json" in str(e.value)


def test_bad_operating_inputs():
    f = Fiber(FiberParams())
    with pytest.raises(InputError, match="NaN"):
        f.force(float("nan"), 0.1)
    with pytest.raises(InputError, match="rating"):
        f.force(psi_to_Pa(450.0), 0.1)
