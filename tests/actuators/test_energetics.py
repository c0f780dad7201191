"""Working fluid and bladder energetics (issue 7): the paper's Figs. 1 and 3 and its '190 %' claim.

Figures are from the model with its documented physical defaults (docs/energetics.md);
none is fitted to the paper. Bands say where their width comes from.
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from mckibben_biped.actuators import kernels as K
from mckibben_biped.actuators.bladder import (LatexBladder, LdpeBladder, _GL_W, _GL_X, braid_radius, braid_radius_deps,
                               neo_hookean_tube)
from mckibben_biped.actuators.energetics import (COMPARE_PA, DEFAULT_PRESSURES_PA, PAPER_75PSI, Setup, comparison,
                                  contraction_cycle, sweep, thresholds)
from mckibben_biped.actuators.errors import InputError
from mckibben_biped.actuators.fiber import FiberParams
from mckibben_biped.actuators.fluid import (HydraulicFluid, PneumaticFluid, gas_charge_energy_adiabatic,
                             gas_charge_energy_isothermal, liquid_charge_energy)
from mckibben_biped.actuators.units import psi_to_Pa

FIBER = FiberParams()
TERMS = ("pdv_J", "inflation_J", "charge_J", "fluid_in_J", "mechanical_J", "elastic_J", "friction_J", "fold_J")


@pytest.fixture(scope="module")
def points():
    return sweep(DEFAULT_PRESSURES_PA, Setup())


@pytest.fixture(scope="module")
def cmp75():
    return comparison(Setup())


def _eff(points, fluid, bladder):
    return {p.pressure_Pa: p.efficiency for p in points if p.fluid == fluid and p.bladder == bladder}


# -- invariants ---------------------------------------------------------------

@pytest.mark.parametrize("setup", [
    Setup(),
    Setup(pneumatic=PneumaticFluid(process="adiabatic"), dead_volume_m3=3e-5),
    Setup(latex=LatexBladder(friction=0.2), ldpe=LdpeBladder(friction=0.2),
          hydraulic=HydraulicFluid(air_fraction=0.02)),
], ids=["default", "adiabatic+dead-volume", "friction+entrained-air"])
def test_energy_terms_nonnegative_efficiency_in_unit_interval_ledger_closes(setup):
    pts = sweep(list(DEFAULT_PRESSURES_PA) + [psi_to_Pa(1.0)], setup)  # 1 psi: latex below contact
    assert len(pts) == 4 * (len(DEFAULT_PRESSURES_PA) + 1)
    for p in pts:
        for t in TERMS:
            assert getattr(p, t) >= 0.0, (p.fluid, p.bladder, p.pressure_Pa, t)
        assert 0.0 <= p.efficiency <= 1.0
        # fluid_in = work + losses is exact algebra; 1e-12 allows for rounding only.
        assert p.closure_rel() < 1e-12


@pytest.mark.parametrize("p_psi", [15.0, 40.0, 75.0, 100.0, 300.0])
def test_ideal_model_efficiency_is_one(p_psi):
    # Inelastic bladder without fold threshold or friction, incompressible fluid: virtual work.
    m = LdpeBladder.ideal().on(FIBER)
    c = contraction_cycle(m, HydraulicFluid(bulk_modulus_Pa=math.inf), psi_to_Pa(p_psi))
    assert c.efficiency == pytest.approx(1.0, abs=1e-9)
    assert c.free_strain == pytest.approx(K.ideal_free_strain(FIBER.alpha0_rad), abs=1e-15)


def test_ordering_ldpe_hydraulic_over_latex_hydraulic_over_latex_pneumatic(points):
    hd, hl, pl = (_eff(points, "hydraulic", "ldpe"), _eff(points, "hydraulic", "latex"),
                  _eff(points, "pneumatic", "latex"))
    for p in DEFAULT_PRESSURES_PA:
        assert hd[p] > hl[p] > pl[p], p


def test_work_is_integral_of_muscle_force_over_stroke():
    # Closed-form W = (1-mu) P dV - dU against trapezoid of the force on 20001 points
    # (error ~ h^2 * F'' ~ 1e-7 relative; 1e-5 leaves room).
    for b in (LatexBladder(friction=0.1), LdpeBladder()):
        m = b.on(FIBER)
        p = COMPARE_PA
        c = contraction_cycle(m, HydraulicFluid(), p)
        e = np.linspace(0.0, c.free_strain, 20001)
        f = np.array([m.net_force(p, x) for x in e])
        assert np.all(f[:-1] > 0.0)  # one root: the muscle pulls all the way to eps_f
        w = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(e))) * FIBER.l0_m
        assert w == pytest.approx(c.mechanical_J, rel=1e-5)


# -- the paper's 75 psi figures ------------------------------------------------

def test_75psi_figures_within_physical_bands(cmp75):
    e = cmp75["efficiency"]
    # Latex hydraulic: 0.82 with E = 1.5 MPa; the literature range E = 1-2 MPa moves it over
    # 0.77-0.87 (the wall energy scales with E). Band 0.74-0.90. The paper's 0.61 lies below:
    # the model has no braid friction by default (docs/energetics.md).
    assert 0.74 <= e["hydraulic_latex"] <= 0.90
    assert not 0.74 <= PAPER_75PSI["hydraulic_latex"] <= 0.90
    # Latex pneumatic, isothermal air: 0.29, E over 1-2 MPa gives 0.27-0.31. Band 0.25-0.33.
    # It excludes adiabatic-compressor air (0.21).
    assert 0.25 <= e["pneumatic_latex"] <= 0.33
    # LDPE hydraulic: 1 less the fold estimate (P_fold/P = 0.4 %) and oil compression
    # (P/2beta = 2e-4). A fold radius half the default would cost 3.4 %: band 0.96-1.
    assert 0.96 <= e["hydraulic_ldpe"] <= 1.0
    # Ratio LDPE oil / latex air: 3.4 (E over 1-2 MPa: 3.2-3.7). Band 3.0-3.9. The paper's 2.9
    # sits just under it: the model's air charge costs more per stroke than the paper's
    # (docs/energetics.md).
    r = cmp75["ratio_ldpe_hydraulic_over_latex_pneumatic"]
    assert 3.0 <= r <= 3.9
    assert r == pytest.approx(e["hydraulic_ldpe"] / e["pneumatic_latex"])


def test_75psi_band_widths_follow_latex_modulus_range():
    lo = comparison(Setup(latex=LatexBladder(modulus_Pa=2e6)))
    hi = comparison(Setup(latex=LatexBladder(modulus_Pa=1e6)))
    assert 0.74 <= lo["efficiency"]["hydraulic_latex"] < hi["efficiency"]["hydraulic_latex"] <= 0.90
    assert 0.25 <= lo["efficiency"]["pneumatic_latex"] < hi["efficiency"]["pneumatic_latex"] <= 0.33
    assert 3.0 <= hi["ratio_ldpe_hydraulic_over_latex_pneumatic"] < lo["ratio_ldpe_hydraulic_over_latex_pneumatic"] <= 3.9


def test_ldpe_gains_over_latex_and_low_activation(cmp75):
    # Free contraction: LDPE reaches the ideal 0.363; latex stops at 0.319 (wall stiffness).
    assert cmp75["free_strain"]["ldpe"] == pytest.approx(K.ideal_free_strain(FIBER.alpha0_rad))
    assert 1.05 < cmp75["free_contraction_gain"] < 1.3
    # Blocked force: only the latex's pre-stretch across its 0.39 mm clearance costs force (~2 %).
    assert 1.0 < cmp75["blocked_force_gain"] < 1.1
    th = thresholds(Setup())
    # Latex needs ~3.3 psi to contract 1 %; LDPE only its fold-flattening estimate ~0.3 psi.
    assert th["activation_Pa"]["ldpe"] < 0.2 * th["activation_Pa"]["latex"]
    assert th["latex_contact_Pa"] < th["activation_Pa"]["latex"]


# -- what-ifs behave as the physics says ----------------------------------------

def test_thicker_latex_costs_efficiency_air_costs_more_than_oil():
    base = comparison(Setup())["efficiency"]
    thick = comparison(Setup(latex=LatexBladder(thickness_m=3.175e-3)))["efficiency"]
    assert thick["hydraulic_latex"] < base["hydraulic_latex"]
    adi = comparison(Setup(pneumatic=PneumaticFluid(process="adiabatic")))["efficiency"]
    assert adi["pneumatic_latex"] < base["pneumatic_latex"]
    dead = comparison(Setup(dead_volume_m3=1e-4))["efficiency"]
    assert dead["pneumatic_ldpe"] < base["pneumatic_ldpe"]
    assert dead["hydraulic_ldpe"] == pytest.approx(base["hydraulic_ldpe"], abs=1e-3)  # oil barely cares


def test_below_contact_pressure_latex_does_nothing():
    m = LatexBladder().on(FIBER)
    pc = m.contact_pressure()
    c = contraction_cycle(m, HydraulicFluid(), 0.5 * pc)
    assert c.mechanical_J == 0.0 and c.efficiency == 0.0 and c.fluid_in_J > 0.0
    assert m.blocked_force(0.5 * pc) == 0.0 and m.free_strain(0.5 * pc) == 0.0


# -- formulas ------------------------------------------------------------------

def test_fluid_charge_energies():
    v, pa = 1e-4, 101325.0
    # Small pressure: the gas tends to a liquid of bulk modulus p_atm (isothermal).
    p = 10.0
    assert gas_charge_energy_isothermal(p, v, pa) == pytest.approx(liquid_charge_energy(p, v, pa), rel=1e-3)
    p = COMPARE_PA
    iso = gas_charge_energy_isothermal(p, v, pa)
    # By hand: 618.4 kPa * 1e-4 * ln(6.103) - 517.1 kPa * 1e-4 = 60.2 J.
    assert iso == pytest.approx(60.2, rel=2e-3)
    assert gas_charge_energy_adiabatic(p, v, pa, 1.4) > iso
    assert liquid_charge_energy(p, v, 1.5e9) == pytest.approx(p * p * v / 3e9)
    assert HydraulicFluid(bulk_modulus_Pa=math.inf).charge_energy(p, v) == 0.0
    assert HydraulicFluid(air_fraction=0.01).charge_energy(p, v) > HydraulicFluid().charge_energy(p, v)


def test_braid_radius_matches_volume_kernel():
    a0 = FIBER.alpha0_rad
    for e in (0.0, 0.1, 0.3):
        r = braid_radius(e, FIBER.r0_m, a0)
        assert math.pi * r * r * FIBER.l0_m * (1 - e) == pytest.approx(K.volume(e, FIBER.r0_m, FIBER.l0_m, a0),
                                                                       rel=1e-12)
        h = 1e-7
        fd = (braid_radius(e + h, FIBER.r0_m, a0) - braid_radius(e - h, FIBER.r0_m, a0)) / (2 * h)
        assert braid_radius_deps(e, FIBER.r0_m, a0) == pytest.approx(fd, rel=1e-7)


def test_latex_restoring_force_is_energy_rate_and_quadrature_converged():
    m = LatexBladder().on(FIBER)
    for e in (0.0, 0.15, 0.3):
        h = 1e-6
        fd = (m.stored_energy(e + h) - m.stored_energy(e - h)) / (2 * h * FIBER.l0_m)
        assert m.restoring_force(e) == pytest.approx(fd, rel=1e-6)
    x, w = np.polynomial.legendre.leggauss(200)
    r_t, t, mu = m.tube
    args = (braid_radius(0.3, FIBER.r0_m, FIBER.alpha0_rad), 0.7, r_t, t, mu, FIBER.l0_m)
    assert neo_hookean_tube(*args, _GL_X, _GL_W)[0] == pytest.approx(neo_hookean_tube(*args, x, w)[0], rel=1e-10)


def test_contact_pressure_near_membrane_estimate():
    # Thin closed tube, ends fixed, incompressible: p ~ (4/3) E t/r * hoop strain at mid-wall.
    b = LatexBladder()
    m = b.on(FIBER)
    r_t = FIBER.r0_m - b.clearance_m
    r_mid = r_t - b.thickness_m / 2
    strain = b.clearance_m * r_t / r_mid / r_mid
    est = 4.0 / 3.0 * b.modulus_Pa * b.thickness_m / r_mid * strain
    # Thick wall (t/r = 0.15) and finite strain: within 20 %.
    assert m.contact_pressure() == pytest.approx(est, rel=0.2)


# -- bad inputs ----------------------------------------------------------------

@pytest.mark.parametrize("make, field", [
    (lambda: LatexBladder(thickness_m=-1e-3), "thickness_m"),
    (lambda: LdpeBladder(thickness_m=-1e-6), "thickness_m"),
    (lambda: LatexBladder(modulus_Pa=0.0), "modulus_Pa"),
    (lambda: LatexBladder(thickness_m=0.02).on(FIBER), "thickness_m"),
    (lambda: HydraulicFluid(bulk_modulus_Pa=-1.0), "bulk_modulus_Pa"),
    (lambda: PneumaticFluid(process="polytropic"), "process"),
    (lambda: contraction_cycle(LdpeBladder().on(FIBER), HydraulicFluid(), 0.0), "pressure_Pa"),
    (lambda: contraction_cycle(LdpeBladder().on(FIBER), HydraulicFluid(), -5e5), "pressure_Pa"),
    (lambda: contraction_cycle(LdpeBladder().on(FIBER), HydraulicFluid(), float("nan")), "pressure_Pa"),
    (lambda: sweep([psi_to_Pa(50.0), 0.0]), "pressure_Pa"),
    (lambda: sweep([psi_to_Pa(50.0)], fluids=("water",)), "fluid"),
    (lambda: contraction_cycle(LdpeBladder().on(FIBER), HydraulicFluid(), 1e5, dead_volume_m3=-1.0),
     "dead_volume_m3"),
])
def test_bad_inputs_raise_input_error_naming_field(make, field):
    with pytest.raises(InputError) as ei:
        make()
    assert ei.value.field == field
    assert field in str(ei.value)


# -- the command ---------------------------------------------------------------

def _parse(argv):
    import mckibben_biped.tools.cli.energetics as cmd
    p = argparse.ArgumentParser()
    s = p.add_subparsers()
    cmd.register(s)
    return p.parse_args(["energetics", *argv])


def test_command_writes_json_and_png(tmp_path, capsys):
    j, png = tmp_path / "e.json", tmp_path / "e.png"
    a = _parse(["--json", str(j), "--plot", str(png), "--pressures-psi", "15,50", "75", "100"])
    assert a.func(a) == 0
    rep = json.loads(j.read_text())
    assert len(rep["points"]) == 16
    for p in rep["points"]:
        assert p["fluid"] in ("hydraulic", "pneumatic") and p["bladder"] in ("latex", "ldpe")
        assert {"pressure_psi", "efficiency"} <= set(p)
    c = rep["comparison_75psi"]
    assert c["pressure_psi"] == pytest.approx(75.0)
    assert set(c["efficiency"]) == {"hydraulic_latex", "pneumatic_latex", "hydraulic_ldpe", "pneumatic_ldpe"}
    assert rep["gains_75psi"]["free_contraction"] > 1 and rep["gains_75psi"]["blocked_force"] > 1
    assert rep["activation"]["activation_psi"]["ldpe"] < rep["activation"]["activation_psi"]["latex"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temp files left behind
    out = capsys.readouterr().out
    assert "75.0" in out and "LDPE" in out


def test_command_what_if_and_bad_input(tmp_path, capsys):
    j = tmp_path / "air.json"
    a = _parse(["--json", str(j), "--fluid", "pneumatic", "--latex-thickness-mm", "3.2",
                "--air-process", "adiabatic", "--pressures-psi", "75"])
    assert a.func(a) == 0
    rep = json.loads(j.read_text())
    assert {p["fluid"] for p in rep["points"]} == {"pneumatic"}
    a = _parse(["--latex-thickness-mm", "-1"])
    assert a.func(a) == 2
    assert "thickness_m" in capsys.readouterr().err
    a = _parse(["--pressures-psi", "0"])
    assert a.func(a) == 2
    assert "--pressures-psi" in capsys.readouterr().err
