"""The energetics report: the JSON view (psi beside Pa), the Figs. 1 and 3 plot and the table
(`mckibben energetics` prints them; the physics is actuators/energetics.py)."""
from __future__ import annotations

import math
from dataclasses import asdict

from mckibben_biped.actuators import energetics as E
from mckibben_biped.actuators.units import Pa_to_psi, psi_to_Pa
from mckibben_biped.tools.io.files import save_figure


def _finite(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


def build_report(setup: E.Setup, pressures_psi, fluids) -> dict:
    """Everything the JSON holds, psi added beside Pa at this edge."""
    pts = E.sweep([psi_to_Pa(p) for p in pressures_psi], setup, fluids)
    points = []
    for pt in pts:
        d = pt.as_dict()
        d["pressure_psi"] = Pa_to_psi(pt.pressure_Pa)
        points.append(d)
    cmp_ = E.comparison(setup)
    cmp_["pressure_psi"] = Pa_to_psi(cmp_["pressure_Pa"])
    for k in ("ratio_ldpe_hydraulic_over_latex_pneumatic", "improvement_percent", "free_contraction_gain",
              "blocked_force_gain"):
        cmp_[k] = _finite(cmp_[k])
    th = E.thresholds(setup)
    act = {
        "activation_strain": th["activation_strain"],
        "activation_psi": {k: _finite(Pa_to_psi(v)) for k, v in th["activation_Pa"].items()},
        "latex_contact_psi": Pa_to_psi(th["latex_contact_Pa"]),
        "ldpe_fold_psi": Pa_to_psi(th["ldpe_fold_Pa"]),
    }
    act["activation_pressure_reduction_psi"] = (
        None if None in act["activation_psi"].values()
        else act["activation_psi"]["latex"] - act["activation_psi"]["ldpe"])
    return {
        "command": "energetics",
        "definition": "efficiency = int F dx over an isobaric contraction from eps=0 to free strain / "
                      "(P dV + latex inflation + compression energy of the final charge, lost at vent)",
        "setup": asdict(setup),   # non-finite values become null in the one JSON encoder (tools/io/files.to_json)
        "points": points,
        "comparison_75psi": cmp_,
        "gains_75psi": {"free_contraction": cmp_["free_contraction_gain"],
                        "blocked_force": cmp_["blocked_force_gain"]},
        "activation": act,
    }


_STYLE = {("hydraulic", "ldpe"): ("C0", "-", "LDPE, hydraulic"),
          ("hydraulic", "latex"): ("C1", "-", "latex, hydraulic"),
          ("pneumatic", "ldpe"): ("C0", "--", "LDPE, pneumatic"),
          ("pneumatic", "latex"): ("C1", "--", "latex, pneumatic")}


def write_plot(path: str, report: dict, setup: E.Setup):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    for key, (c, ls, label) in _STYLE.items():
        sel = [p for p in report["points"] if (p["fluid"], p["bladder"]) == key]
        if sel:
            ax.plot([p["pressure_psi"] for p in sel], [p["efficiency"] for p in sel], color=c, ls=ls,
                    marker="o", ms=3, label=f"model: {label}")
    paper = report["comparison_75psi"]["paper"]
    ax.plot([75], [paper["hydraulic_latex"]], "s", color="C1", mfc="none", ms=9, label="paper: latex, hydraulic")
    ax.plot([75], [paper["pneumatic_latex"]], "^", color="C1", mfc="none", ms=9, label="paper: latex, pneumatic")
    ax.plot([75], [paper["pneumatic_latex"] * paper["ratio_ldpe_hydraulic_over_latex_pneumatic"]], "D",
            color="C0", mfc="none", ms=9, label="paper: LDPE, hydraulic (2.9 x)")
    ax.set_xlabel("gauge pressure (psi)")
    ax.set_ylabel("transduction efficiency (-)")
    ax.set_ylim(0.0, 1.05)
    ax.set_title("Isobaric contraction cycle (cf. paper Figs. 1, 3)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)

    models, fl = setup.models(), setup.fluids()
    keys = list(_STYLE)
    terms = (("mechanical_J", "work out", "C2"), ("elastic_J", "latex strain energy", "C1"),
             ("charge_J", "compression energy vented", "C3"), ("friction_J", "friction", "C7"),
             ("fold_J", "LDPE folds", "C0"))
    bottoms = [0.0] * len(keys)
    cycles = [E.contraction_cycle(models[b], fl[f], E.COMPARE_PA, setup.dead_volume_m3) for f, b in keys]
    for attr, label, c in terms:
        vals = [getattr(cy, attr) for cy in cycles]
        bx.bar(range(len(keys)), vals, bottom=bottoms, color=c, label=label)
        bottoms = [b + v for b, v in zip(bottoms, vals)]
    bx.set_xticks(range(len(keys)), [_STYLE[k][2].replace(", ", "\n") for k in keys], fontsize=8)
    bx.set_ylabel("fluid energy in per cycle (J)")
    bx.set_title("Where the fluid energy goes at 75 psi")
    bx.legend(fontsize=7)
    bx.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure(fig, path)


def format_table(report: dict) -> str:
    keys = list(_STYLE)
    ps = sorted({p["pressure_psi"] for p in report["points"]})
    eff = {(p["fluid"], p["bladder"], p["pressure_psi"]): p["efficiency"] for p in report["points"]}
    head = "P (psi)  " + "  ".join(f"{_STYLE[k][2]:>17}" for k in keys)
    lines = ["transduction efficiency, isobaric contraction cycle", head]
    for pr in ps:
        cells = [eff.get((f, b, pr)) for f, b in keys]
        lines.append(f"{pr:7.1f}  " + "  ".join(f"{c:17.3f}" if c is not None else f"{'-':>17}" for c in cells))
    c = report["comparison_75psi"]
    e = c["efficiency"]
    pa = c["paper"]
    ratio = c["ratio_ldpe_hydraulic_over_latex_pneumatic"]
    a = report["activation"]
    lines += [
        "at 75 psi        model   paper",
        f"  latex, oil    {e['hydraulic_latex']:6.3f}   ~{pa['hydraulic_latex']:.2f} (\"just over 60 %\")",
        f"  latex, air    {e['pneumatic_latex']:6.3f}   ~{pa['pneumatic_latex']:.2f} (\"just under 30 %\")",
        f"  LDPE, oil     {e['hydraulic_ldpe']:6.3f}   ~{pa['pneumatic_latex'] * pa['ratio_ldpe_hydraulic_over_latex_pneumatic']:.2f} (implied)",
        f"  LDPE, oil, the robot's fiber (tuned fit + braid friction)  {c['robot_fiber_hydraulic']['efficiency']:6.3f}",
        f"  LDPE oil / latex air  {ratio:.2f} (+{c['improvement_percent']:.0f} %); paper "
        f"{pa['ratio_ldpe_hydraulic_over_latex_pneumatic']:.1f} (+190 %)" if ratio is not None else
        "  LDPE oil / latex air  n/a",
        f"  LDPE over latex: free contraction x{c['free_contraction_gain']:.3f}, "
        f"blocked force x{c['blocked_force_gain']:.3f}",
        f"activation ({a['activation_strain']:.0%} free strain): latex {a['activation_psi']['latex']:.2f} psi, "
        f"LDPE {a['activation_psi']['ldpe']:.2f} psi; latex reaches the braid at {a['latex_contact_psi']:.2f} psi",
    ]
    return "\n".join(lines)
