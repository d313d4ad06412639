"""Stage 7, balance: where the emitted flux went.

emitted = sum of absorbed per object + escaped + residual + balance_error. The shooting stage adds
up exactly, and so does the lamp side (lamp_side.py: every patch's split sums to 1, no sampling);
the first bounce on each object is scaled to the lamp side's flux there (membership.first_bounce,
the factors in decisions), so balance_error is rounding, plus the lamp side's flux on objects whose
patch centroids the direct stage found unlit (which cannot be scaled).
light_output_ratio = escaped / bare-lamp flux, the
bare-lamp flux sum_e Phi_e eta_e with eta_e the lamp's efficiency alone: its light shot through its
own rows only (the lamp side's hits on itself, re-reflected with its reflectance rho_e until less
than 1e-9 of it is left, the rest by the geometric series); for rho_e = 0 that is 1 - F_e, F_e its
self fraction. escaped_over_emitted is escaped / emitted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Balance:
    absorbed: dict  # object name -> flux
    escaped: float
    balance_error: float
    standard_error: float  # of the lamp side: 0 (every patch, no sampling)
    light_output_ratio: float
    escaped_over_emitted: float
    decisions: dict  # escaped_direct, escaped_indirect, reflected_first_bounce


def balance_stage(s, m, lamp, x) -> Balance:
    """Stage 7 (module docstring); m, lamp, x: Members, LampSide, Exchange."""
    objs = s.objs
    receiver_side = np.zeros(len(objs), dtype=bool)
    receiver_side[np.unique(m.pat.obj[:s.n_pat])] = True  # objects whose front-side direct flux is counted at patches
    absorbed = _absorbed(s, m, lamp, x, receiver_side)
    escaped_dir, bare = _lamp_terms(s, lamp)
    escaped = escaped_dir + x.shot.escaped
    balance_error = s.total_emitted - sum(absorbed.values()) - escaped - x.residual
    return Balance(absorbed=absorbed, escaped=escaped, balance_error=balance_error, standard_error=0.0,
                   light_output_ratio=escaped / bare if bare > 0 else 0.0,
                   escaped_over_emitted=escaped / s.total_emitted,
                   decisions={"escaped_direct": escaped_dir, "escaped_indirect": x.shot.escaped,
                              "reflected_first_bounce": float(m.u0.sum()),
                              "direct_flux_scaled": {
                                  "factors": m.scales,
                                  "why": "per emitter, the patches' direct flux (E at the centroids x areas) scaled "
                                         "to the lamp side's flux: per object in the lamp's near field, by one "
                                         "factor on the others (membership.first_bounce); E_direct at the points "
                                         "is reported unscaled"}})


def _absorbed(s, m, lamp, x, receiver_side) -> dict:
    """Per object: direct and indirect flux absorbed at its patches, on its back sides, and the lamp
    side's share for the objects that have no patches counting it."""
    objs, pat = s.objs, m.pat
    absorbed = {o.name: 0.0 for o in objs}
    direct_abs = (1.0 - pat.rho) * m.phi_d + x.shot.absorbed
    for k, o in enumerate(objs):
        absorbed[o.name] += float(direct_abs[pat.obj == k].sum()) + float(x.shot.back_absorbed[k])
    for e in s.emit_idx:
        phi = s.emitted[objs[e].name]
        L = lamp.lamps[e]
        for k, o in enumerate(objs):
            absorbed[o.name] += phi * float(L.back[k])
            if not receiver_side[k]:
                absorbed[o.name] += phi * float(L.front[k])
    return absorbed


def _lamp_terms(s, lamp):
    """(escaped directly, bare-lamp flux) over the emitters."""
    escaped_dir = 0.0
    bare = 0.0
    for e in s.emit_idx:
        phi = s.emitted[s.objs[e].name]
        L = lamp.lamps[e]
        escaped_dir += phi * (1.0 - L.front.sum() - L.back.sum())
        rho_e = s.objs[e].reflectance if s.indirect else 0.0
        bare += phi * bare_efficiency(L, e, rho_e)
    return escaped_dir, bare


def bare_efficiency(L, e: int, rho: float, stop: float = 1e-9) -> float:
    """The fraction of a lamp's light that leaves it when it is alone (module docstring): L its
    LampFractions, e its object index, rho its reflectance."""
    a = L.areas
    u = a / a.sum()
    own = L.rows_front[:, e] + L.rows_back[:, e]
    out = float(u @ (1.0 - own))
    if rho <= 0:
        return out
    f = float(u @ own)
    while True:
        u = rho * np.bincount(L.self_dst, weights=L.self_frac * u[L.self_src], minlength=len(a))
        if u.sum() <= stop:
            break
        out += float(u @ (1.0 - own))
    return out + float(u.sum()) * (1.0 - f) / (1.0 - rho * f)
