"""actuators/chambers.py: the oil-compression energy against the work p dV it stands for."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from mckibben_biped.actuators import chambers as C

V, BETA = 2.0e-5, 1.5e9          # a chamber's volume (m^3) and the oil's bulk modulus (Pa)


@pytest.mark.parametrize("p_ref, p", [(0.0, 2.0e6), (1.0e5, 2.07e6), (2.0e6, 3.0e5)])
def test_compression_energy_is_the_work_p_dv_of_the_compressed_oil(p_ref, p):
    """Compressing oil by dp shrinks it by V dp / beta; the work is the integral of p over that
    volume, taken here by quadrature, independently of the closed form."""
    work, _ = quad(lambda q: q * V / BETA, p_ref, p)
    assert C.compression_energy(V, p, p_ref, 1.0 / BETA) == pytest.approx(work, rel=1e-12)
    assert C.compression_energy(V, p, p_ref, 0.0) == 0.0     # rigid oil stores nothing


@pytest.mark.parametrize("n", [10, 100, 1000])
def test_booked_compression_power_sums_to_the_energy_to_first_order(n):
    """The cylinder books p_end q_comp per step (actuators/cylinder.py): over a uniform ramp of n
    steps that sum exceeds the stored energy by exactly V dp (p1 - p0) / (2 beta), dp = (p1 - p0)/n:
    first order in the step, as the docstring says."""
    p0, p1, dt = 1.0e5, 2.0e6, 1e-3
    ps = np.linspace(p0, p1, n + 1)
    booked = sum(b * C.compression_flow(V, a, b, 1.0 / BETA, dt) * dt for a, b in zip(ps[:-1], ps[1:]))
    stored = C.compression_energy(V, p1, p0, 1.0 / BETA)
    dp = (p1 - p0) / n
    assert booked - stored == pytest.approx(V * dp * (p1 - p0) / (2 * BETA), rel=1e-6)
