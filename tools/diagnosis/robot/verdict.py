"""The `unexplained` verdict (where, the best candidates, what the residual points to) and the
inverse-dynamics check of a named candidate."""
from __future__ import annotations

from mckibben_biped.gaits import JOINTS

from . import run_folder as D
from . import inverse_dynamics as RID
from .binned_gap import BinnedRunGap
from .effects import REGISTRY, Setup

NOT_IN_LIST = {
    "joint_spring": "an elastic element at a joint (torque proportional to its angle)",
    "link_length": "a thigh or shank of another length than the MJCF's",
    "foot_geometry": "a sole of another length or position (contact shape, not mass)",
}


def unexplained_verdict(pb: BinnedRunGap, Ynom, ranking, idl, above, above_train, contact: dict | None = None) -> dict:
    """{"effect": "unexplained", "joint" | "segment", ...}: a leg length the stance kinematics reads
    (contact: stance_kinematics.contact_check), else where the missing torque lives (the
    inverse-dynamics residuals idl, which hold up under gait divergence), else where the replay's
    residual is largest (weak: a diverged gait spreads it), the best candidates and how little
    each closes, and what the residual points to."""
    v = {"effect": "unexplained", "joint": None}
    st = contact or {}
    if st.get("length"):
        # the nominal's sole under the floor (or above it) through one leg's whole stance: that leg's
        # length; a direct geometric reading, ahead of the torque residuals it also moves
        v["segment"] = st["length"]
        v["localised_by"] = f"stance kinematics: {sole_offset_words(st['heights'])}: a {v['segment']} of another length"
    elif idl.get("available") and (idl.get("joint") or idl.get("segment")):
        v["joint"] = idl.get("joint")
        if idl.get("segment"):
            v["segment"] = idl["segment"]
        v["localised_by"] = "inverse-dynamics residual in swing (" + (idl.get("note") or "one joint") + ")"
    else:
        r2 = pb.resid(Ynom) ** 2
        names = [c.name for c in pb.chans]
        shares = {jn: float(r2[..., pb.joint == jn].sum()) for jn in JOINTS}
        feet = {s_: float(r2[..., names.index(f"foot_{s_}.normal_force_N")].sum())
                for s_ in "rl" if f"foot_{s_}.normal_force_N" in names}
        jbest = max(shares, key=shares.get)
        # every joint judged in swing and none carrying a residual: friction, springs, backlash, a
        # segment's mass or length all act in swing too, so what is left acts only while a foot
        # is on the ground: the contact of one foot (its sole, its compliance). Which foot: the one
        # whose normal force the replay misses more.
        clean_swing = bool(idl.get("available") and idl.get("per_joint")
                           and all(e.get("chi2") is not None for e in idl["per_joint"].values()))
        if clean_swing and st.get("one_sided_contact"):
            v["segment"] = st["one_sided_contact"]
            v["localised_by"] = ("inverse dynamics clean in every joint's swing, so a stance or contact effect; "
                                 + cop_words(st))
        elif feet and clean_swing:
            v["segment"] = f"foot_{max(feet, key=feet.get)}"
            v["localised_by"] = ("inverse dynamics clean in every joint's swing, so a stance or contact effect; the "
                                 "foot whose normal force holds the larger replay residual")
        else:
            if feet and max(feet.values()) > shares[jbest]:
                v["segment"] = f"foot_{max(feet, key=feet.get)}"
            else:
                v["joint"] = jbest
            v["localised_by"] = ("largest share of the replay residual (weak: the inverse-dynamics residuals do not "
                                 "judge every joint's swing, or show nothing there)")
    v["best_candidates"] = [{"effect": r["effect"], "at": r["joint"] or r["segment"], "gap_closed": r["gap_closed"],
                             "train_rss": r["train_rss"]}
                            | ({"contradicted_by_inverse_dynamics": r["inverse_dynamics_check"]["reason"]}
                               if (r.get("inverse_dynamics_check") or {}).get("contradicted") else {})
                            for r in ranking[:3]]
    v["train_only"] = bool(above_train and not above)
    words = []
    jn = v.get("joint")
    if idl.get("available") and jn and idl["per_joint"].get(jn, {}).get("chi2"):
        e = idl["per_joint"][jn]
        words.append(f"{jn} needs {e['rms_Nm']:.3g} N m RMS of torque in swing that the nominal model does not "
                     f"have (energy {e['energy_J']:+.3g} J over the run: {'dissipated' if e['energy_J'] < 0 else 'supplied'})")
        if e.get("angle_corr") is not None and abs(e["angle_corr"]) >= 0.8:
            words.append(f"it follows the joint angle (correlation {e['angle_corr']:+.2f}, slope "
                         f"{e['angle_slope_Nm_per_rad']:.3g} N m/rad): an elastic element (a spring) at the joint")
        elif e.get("rate_corr") is not None and abs(e["rate_corr"]) >= 0.8:
            words.append(f"it follows the joint rate (correlation {e['rate_corr']:+.2f}): damping of a form "
                         "the list lacks")
    for r in ranking[:1]:
        if r.get("significant") and r.get("train_best") is False:
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         "held-out gap, but another fitted candidate matches the train cycles better: no specific match")
        dn = r.get("distinct_from_nominal")
        if dn and not dn["distinct"]:
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         f"held-out gap, but its replay is {dn['candidate_vs_nominal']:.3g} from the nominal's, not above "
                         f"{dn['factor']:g}x the {dn['nominal_drift']:.3g} that {dn['replays']} replays a hair apart differ by: "
                         "indistinguishable from the valve switching's own drift")
        if (r.get("inverse_dynamics_check") or {}).get("contradicted"):
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         f"held-out gap but is contradicted by the inverse dynamics: "
                         f"{r['inverse_dynamics_check']['reason']}")
        sk = r.get("stance_kinematics_check") or {}
        if sk.get("contradicted"):
            words.append(f"{r['effect']} at {r['joint'] or r['segment'] or 'all joints'} closes {r['gap_closed']:.2f} of the "
                         f"held-out gap but is contradicted by the stance kinematics: {sk['reason']}")
    if v.get("segment"):
        words.append(f"a body property of {v['segment']} (mass distribution, length or contact shape) that no "
                     "mass-scale or contact candidate reproduces")
    v["points_to"] = words
    return v


def id_check(pb: BinnedRunGap, log: D.RobotLog, entry: dict, idl: dict, cols_nom: dict) -> dict:
    """The inverse-dynamics consistency of a fitted candidate (inverse_dynamics.consistency): its full
    replay's logged motion and torque through the same pipeline as the log's, against the log's.
    A contradicted best candidate is not named, and the run is `unexplained`: the list's best
    match of the replay residual is physically wrong, so the gap has a cause outside the list, and
    the next candidates, which match less of the same residual, are not named in its place."""
    import dataclasses
    if not idl.get("available"):
        return {"checked": False, "contradicted": False, "reason": idl.get("reason")}
    eff = REGISTRY[entry["effect"]]
    _, cols = pb.sim.run(eff.apply(Setup(), entry["joint"] or entry["segment"], entry["params"]))
    cand = RID.localise(dataclasses.replace(log, cols=cols), pb.sim.model_path, pb.n_cycles, cols_nom,
                        ref_cache=pb.id_ref_cache)
    return RID.consistency(idl, cand)


# Effects on the encoder side: the log's angle differs from the joint's own, so the nominal MJCF's
# forward kinematics of the logged pose misplaces that leg's sole with no length changed (a hip_l
# backlash of 0.03 rad moved the nominal left sole through its stance like a shank_l length).
ENCODER_SIDE = {"joint_backlash"}


def sole_offset_words(h: dict) -> str:
    """The stance height check's reading in words: where the nominal sole is against the floor."""
    leg, other = h["leg"], "rl".replace(h["leg"], "")
    mm = lambda s: -h["per_foot"][s]["mean_m"] * 1000
    where = "under" if mm(leg) > 0 else "above"
    return (f"at the logged pose the nominal MJCF puts the {leg} sole {abs(mm(leg)):.1f} mm {where} the floor "
            f"through its stance (the other foot {mm(other):+.1f} mm under it)")


def cop_words(contact: dict) -> str:
    """The centre-of-pressure check's reading in words: which foot's moved, how far, against the other's."""
    c = contact["centre_of_pressure"]
    return (f"the centre of pressure of {contact['one_sided_contact']} moved "
            f"{c['per_foot'][c['leg']]['rms_m'] * 1000:.3g} mm RMS against the replay's, {c['ratio']:.2f}x the other foot's")


def stance_verdict(contact: dict, per, effect: str | None = None) -> dict:
    """Does the stance kinematics (stance_kinematics.contact_check) contradict a named candidate of
    kind `per` ("joint", "segment" or None, a global one)? A leg's length differs: every candidate
    (none changes a segment's length) but an encoder-side one (ENCODER_SIDE). One foot's contact
    changed alone: a global candidate."""
    if contact.get("length"):
        if effect in ENCODER_SIDE:
            # the logged angle is not the joint's: forward kinematics of the logged pose moves that
            # leg's sole by itself, so the offset is what this candidate predicts, not against it
            return {"contradicted": False, "exempt": f"{effect} offsets the logged angle from the joint's"}
        return {"contradicted": True, "segment": contact["length"],
                "reason": f"{sole_offset_words(contact['heights'])}: a segment length no candidate changes"}
    if per is None and contact.get("one_sided_contact"):
        return {"contradicted": True, "segment": contact["one_sided_contact"],
                "reason": cop_words(contact) + ": a one-sided contact change, which an effect acting on both "
                          "feet alike does not make"}
    return {"contradicted": False}
