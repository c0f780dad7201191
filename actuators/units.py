"""Unit conversions at the edges. Everything inside the code is SI.

psi, lbf and in appear only where a user types or reads them; these named
functions are the only place the factors live.
"""
from __future__ import annotations

PSI_PA = 6894.757293168361  # 1 psi in Pa (exact from lbf/in^2 definitions)
LBF_N = 4.4482216152605     # 1 lbf in N (exact)
IN_M = 0.0254               # 1 in in m (exact)


def psi_to_Pa(psi):
    return psi * PSI_PA


def Pa_to_psi(pa):
    return pa / PSI_PA


def lbf_to_N(lbf):
    return lbf * LBF_N


def N_to_lbf(n):
    return n / LBF_N


def in_to_m(inch):
    return inch * IN_M


def m_to_in(m):
    return m / IN_M


LITRE_M3 = 1e-3             # 1 L in m^3 (exact)
LPM_M3_S = LITRE_M3 / 60.0  # 1 L/min in m^3/s (exact)


def lpm_to_m3_s(lpm):
    return lpm * LPM_M3_S


def m3_s_to_lpm(q):
    return q / LPM_M3_S


def litre_to_m3(litre):
    return litre * LITRE_M3


def m3_to_litre(v):
    return v / LITRE_M3
