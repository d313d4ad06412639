"""The scene solve's results: SceneResult, SurfaceResult, and their assembly from the stages' outputs.

    scene_result(scene, setup, direct, members, lamp, exchange, gather, balance, seconds) -> SceneResult

decisions holds, in this order: offset_m, indirect (when skipped or off), emitters (per emitter: the
direct stage's, then "exchange" from membership and "lamp_side"), exchange (when rows were computed;
with stand_ins and bright_gather) and balance. error_estimate combines the direct stage's estimates
(scene_error_estimate).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...accuracy.estimate import ErrorEstimate, combine
from ...core.stats import summary


@dataclass
class SurfaceResult:
    name: str
    points: np.ndarray  # (R, 3) patch centroids or grid points (not offset)
    normals: np.ndarray
    areas: np.ndarray | None  # (R,) patch areas; None for a grid
    e: np.ndarray  # total, lux or W/m2
    e_direct: np.ndarray
    e_indirect: np.ndarray
    stats: dict  # min, mean (area-weighted for receivers), max, u0, ud


@dataclass
class SceneResult:
    unit: str  # "lux" or "W/m2"
    flux_unit: str  # "lm" or "W"
    receivers: list
    grids: list
    emitted_flux: float
    absorbed_flux: dict  # object name -> flux
    escaped_flux: float
    residual_flux: float
    balance_error: float
    balance_standard_error: float
    iterations: int
    converged: bool
    light_output_ratio: float
    escaped_over_emitted: float
    decisions: dict = field(default_factory=dict)
    seconds: float = 0.0
    patches: int = 0
    error_estimate: dict = field(default_factory=dict)  # {rms, max, how, per_emitter, ...}: scene_error_estimate
    # every exchange patch: corners (N, 3, 3) m, object (N,) index into scene.objects, radiosity
    # (N,) of its front side, lm/m2 or W/m2 (reflected light only; a lamp's own exitance is not in it)
    patch_radiosity: dict = field(default_factory=dict)


def scene_result(scene, s, d, m, lamp, x, g, b, seconds: float) -> SceneResult:
    """The SceneResult of the stages' outputs (Setup, Direct, Members, LampSide, Exchange, Gather,
    Balance)."""
    receivers, grids = surfaces(s, m, d, g)
    dec = dict(s.decisions)
    dec["emitters"] = {name: {**de, "exchange": m.decisions[name], "lamp_side": lamp.decisions[name]}
                       for name, de in d.decisions.items()}
    if x.decisions is not None:
        dec["exchange"] = x.decisions
    if g.decisions:
        dec["exchange"] = {**dec.get("exchange", {}), "bright_gather": g.decisions}
    if g.receivers_gather:
        ex = dec["exchange"] = dict(dec["exchange"])
        ex["levels"] = {**ex["levels"], "receivers_gather": g.receivers_gather}
    dec["balance"] = b.decisions
    return SceneResult(
        unit=scene.result_unit, flux_unit=scene.flux_unit, receivers=receivers, grids=grids,
        emitted_flux=s.total_emitted, absorbed_flux=b.absorbed, escaped_flux=b.escaped, residual_flux=x.residual,
        balance_error=b.balance_error, balance_standard_error=b.standard_error, iterations=x.shot.iterations,
        converged=bool(x.converged or not s.indirect), light_output_ratio=b.light_output_ratio,
        escaped_over_emitted=b.escaped_over_emitted, decisions=dec, seconds=seconds, patches=m.n_ex,
        patch_radiosity={"corners": m.pat.corners, "object": m.pat.obj, "radiosity": g.radiosity},
        error_estimate=scene_error_estimate(d.estimates, d.per_emitter, receivers + grids, x.residual,
                                         s.total_emitted, (x.decisions or {}).get("levels"),
                                         _patches_direct(d, x) if grids else None))


# how much of the receivers' patches' relative direct error reaches a grid point's E_indirect, relative
# to E_indirect: their flux is scaled to the lamp side's, so only its redistribution passes, averaged over the
# patches the point sees. Measured by bench/budget.py on blend_scenes/room (E_indirect 50 % of E, the exchange
# at factor 4): the patches at 4 x the accuracy 0.005 (focused 24, estimated 0.65 %) moved E by 0.030 % RMS
# (factor 0.091), at 10 x (focused 12, 1.49 %) by 0.036 % (0.048); taken as 0.15, half again above the largest
PATCH_PROPAGATION = 0.15


def _patches_direct(d, x):
    """(rms, max) of the patches' direct estimate when they ran at their own accuracy, else None."""
    if d.patch_estimates == d.estimates or not d.patch_estimates:
        return None
    rms = [v.get("rms") for v in d.patch_estimates.values()]
    mx = [v.get("max") for v in d.patch_estimates.values()]
    if any(r is None for r in rms):
        return None
    return float(max(rms)), float(max(m or 0.0 for m in mx))


def surfaces(s, m, d, g):
    """(receivers, grids): a SurfaceResult per receiver object (its patches) and per grid."""
    pat = m.pat
    receivers = []
    for k, o in enumerate(s.objs):
        if o.role != "receiver":
            continue
        sel = np.nonzero(pat.obj[:s.n_pat] == k)[0]
        receivers.append(surface(o.name, pat.centroids[sel], pat.normals[sel], pat.areas[sel], d.e_dir[sel],
                                 g.e_patches[sel]))
    grids = []
    start = s.n_pat
    for gi, gr in enumerate(s.grids):
        ed = d.e_dir[start:start + len(gr.points)]
        start += len(gr.points)
        ei = g.e_grids[gi] if g.e_grids else np.zeros(len(ed))
        grids.append(surface(gr.name, gr.points, gr.normals, None, ed, ei))
    return receivers, grids


def surface(name, points, normals, areas, ed, ei) -> SurfaceResult:
    e = ed + ei
    st = summary(e, areas)
    st["ud"] = float(st["min"] / st["max"]) if st["max"] > 0 else 0.0
    return SurfaceResult(name, points, normals, areas, e, ed, ei, st)


def scene_error_estimate(per_emitter: dict, e_per_emitter: dict, surfaces, residual: float, emitted: float,
                         levels: dict | None = None, patches: tuple | None = None) -> dict:
    """The summary's error_estimate: the direct stage's relative error, from each emitter's estimate
    (accuracy.py). At a point E_direct = sum_e E_e, so its relative error is a mean of the lamps'
    relative errors r_e weighted by w_e = E_e / E_direct; by Jensen's inequality its square is at
    most sum_e w_e r_e^2. Taking each lamp's r_e^2 at its mean rms_e^2 gives rms^2 = sum_e W_e rms_e^2,
    W_e the mean of w_e over the points (a weighted mean of the lamps' estimates: exact for one
    lamp, conservative where errors of lamps lit together partly cancel); max <= max_e max_e.
    Relative to E = E_direct + E_indirect it is no larger (E >= E_direct). levels: the exchange's
    decisions["levels"] (exchange.py), when it ran on levels: their last difference (relative to E)
    estimates the indirect part, which then joins by the same rule (accuracy/estimate.combine) with
    the weights W_direct, W_indirect (the shares of E) and the indirect estimate relative to
    E_indirect (the difference over W_indirect). patches: (rms, max) of the receivers' patches' direct
    light when it ran at a looser accuracy than the points' (direct.patch_accuracy): PATCH_PROPAGATION x
    it reaches E_indirect, added to the whole in quadrature (an independent error) with its share."""
    rms = [v.get("rms") for v in per_emitter.values()]
    known = all(r is not None for r in rms) and bool(rms)
    e = np.concatenate([s.e for s in surfaces]) if surfaces else np.zeros(0)
    ei = np.concatenate([s.e_indirect for s in surfaces]) if surfaces else np.zeros(0)
    share = float(ei.sum() / e.sum()) if e.sum() > 0 else 0.0
    ind = levels.get("estimate") if levels else None
    if known:
        tot = sum(e_per_emitter.values())
        lit = tot > 0
        w = [float(np.mean(e_per_emitter[k][lit] / tot[lit])) if lit.any() else 1.0 / len(rms)
             for k in per_emitter]
        whole = combine([(wk, ErrorEstimate.from_dict(v)) for wk, v in zip(w, per_emitter.values())], "")
        if ind is not None and 0 < share < 1:
            r_i = ind / share
            whole = combine([(1.0 - share, whole), (share, ErrorEstimate(r_i, max(r_i, (levels.get("estimate_max") or 0.0)
                                                                                   / share), ""))], "")
    prop = None
    if known and patches is not None:
        prop = (share * PATCH_PROPAGATION * patches[0], share * PATCH_PROPAGATION * patches[1])
        whole = ErrorEstimate(float(np.hypot(whole.rms, prop[0])), float(whole.max + prop[1]), "")
    direct_how = ("direct stage: each emitter's estimate (per_emitter; a pilot at two resolutions, as the "
                  "irradiance command's), combined as rms^2 = sum_e W_e rms_e^2 (W_e: the emitter's mean share "
                  "of E_direct over the points), max = the largest")
    covered = ind is not None and known
    sampled = covered and bool(levels.get("max_over_a_sample"))
    return {
        "rms": whole.rms if known else None,
        "max": whole.max if known else None,
        "how": ((direct_how + "; the indirect part: the exchange levels' Richardson estimate (decisions "
                 "exchange.levels), joined by the same rule with the shares of E as weights" if covered else
                 direct_how + "; relative to E it is at most that (E >= E_direct).") if known else
                "direct stage not estimated for " + ", ".join(k for k, v in per_emitter.items()
                                                             if v.get("rms") is None)),
        "covers": ("E_direct (the lamps' light with their self-shadowing and the occluders)"
                   + ("; E_indirect's patch size in the exchange (two levels' Richardson estimate; without grid points "
                      "the pilot's, scaled to the reported patches when they ran)" if covered else "")),
        "not_covered": (("E_indirect: the exchange hemicube's resolution and the final gather are not estimated"
                         + ("; its max is the largest over the pilot's sample of patches" if sampled else "")
                         if covered else
                         "E_indirect: the patch size (piecewise-constant radiosity), the exchange hemicube's "
                         "resolution and the final gather are not estimated; compare runs at two patch sizes "
                         "or exchange resolutions") + ". The stopping residual is residual_share of the emitted flux"),
        "indirect_share": share,
        "indirect_estimate": ind,
        "residual_share": residual / emitted if emitted > 0 else 0.0,
        "patches_direct": None if prop is None else {
            "rms": prop[0], "max": prop[1], "patches_rms": patches[0], "patches_max": patches[1],
            "how": (f"the receivers' patches' direct estimate (rms {patches[0]:.3g}, at their own accuracy) x "
                    f"{PATCH_PROPAGATION:g} (the part that reaches E_indirect) x the indirect share; added in "
                    "quadrature to rms, to max")},
        "per_emitter": per_emitter}
