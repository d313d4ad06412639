"""Stage 4, membership: the emitters that only absorb and block join the exchange where it matters.

An emitter whose reflectance is > 0 is in the exchange from the start (patches.py). One without is
added, as an absorber and blocker of reflectance 0, when its bounding sphere would intercept at
least `tolerance` of the first-bounce reflected flux (core/geometry.sphere_interception: the upper
bound (r/d)^2 per shooting patch, weighted by its first-bounce flux; a luminaire's reflector);
otherwise it is left out ("lamp left out of the exchange"). Also gives the first bounce: the direct
flux per exchange patch phi_d, the unshot flux u0 = rho phi_d and the shooting patches (rho > 0). An
emitter that reflects gets its own light on its own patches from the lamp side's lines
(lamp_side.py: Phi_e (A_i / A_e) f_ij from its patch i to its patch j), which the direct stage left
out: the same lines then give its balance, so that part closes exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.geometry import sphere_interception
from ...core.mesh import bounding_sphere
from .patches import ExchangePatches, exchange_patches

NEAR_FIELD = 1.0  # near_objects: a patch wider than this x its distance to the lamp (first_bounce)


@dataclass(frozen=True)
class Members:
    pat: ExchangePatches  # every exchange patch: stage 1's, then the lamps that joined (rho 0)
    p_off: np.ndarray  # (n_ex, 3) their centroids, offset
    phi_d: np.ndarray  # (n_ex,) direct flux on each patch's front side
    u0: np.ndarray  # (n_ex,) first-bounce unshot flux rho phi_d
    shooters: np.ndarray  # patches with rho > 0
    include: tuple  # per object: in the exchange
    n_ex: int
    decisions: dict  # emitter name -> its "exchange" decision
    scales: dict  # emitter name -> {object name: the first bounce's scale to the lamp side's flux}


def membership_stage(s, d, lamp, settings) -> Members:
    """Stage 4 (module docstring); d, lamp: the direct stage's Direct and the LampSide."""
    pat, objs = s.pat, s.objs
    phi_d, scales = first_bounce(s, d, lamp)
    shooters = np.nonzero(pat.rho > 0)[0]
    u0 = pat.rho * phi_d
    include = list(s.include)
    dec = {}
    for e in s.emit_idx:
        o = objs[e]
        if include[e]:
            dec[o.name] = "in the exchange: reflectance > 0 (re-emits its light)"
            continue
        if not s.indirect or u0.sum() <= 0:
            dec[o.name] = "left out: no indirect light"
            continue
        c, r = bounding_sphere(o.mesh.vertices)
        f = sphere_interception(s.p_off[shooters], pat.normals[shooters], u0[shooters], c, r)
        if f >= settings.tolerance:
            include[e] = True
            dec[o.name] = (
                f"in the exchange as an absorber and blocker: its bounding sphere may intercept up to "
                f"{f:.3g} of the first-bounce reflected flux (>= tolerance {settings.tolerance:g})")
        else:
            dec[o.name] = (
                f"left out: its bounding sphere intercepts at most {f:.2g} of the first-bounce "
                f"reflected flux (< tolerance {settings.tolerance:g})")
    extra = exchange_patches(objs, [include[k] and objs[k].role == "emitter" and s.rho_eff[k] == 0
                                    for k in range(len(objs))])
    p_off = s.p_off
    if len(extra.areas):
        rho = np.concatenate([pat.rho, extra.rho])
        rho[s.n_pat:] = 0.0
        pat = ExchangePatches(*(np.concatenate([getattr(pat, f), getattr(extra, f)]) for f in
                                ("centroids", "normals", "areas", "corners", "obj")), rho=rho)
        phi_d = np.concatenate([phi_d, np.zeros(len(extra.areas))])
        u0 = np.concatenate([u0, np.zeros(len(extra.areas))])
        p_off = np.concatenate([p_off, extra.centroids + s.d_off * extra.normals])
    return Members(pat=pat, p_off=p_off, phi_d=phi_d, u0=u0, shooters=shooters, include=tuple(include),
                   n_ex=len(pat.areas), decisions=dec, scales=scales)


def first_bounce(s, d, lamp):
    """(phi_d (n_pat,), scales): the direct flux on each patch's front side. Per emitter, the
    centroid rule's flux (E_direct at the centroids x areas) scaled to the lamp side's flux (Phi_e
    x the front fractions: lines over the lamp's every patch, or exact factors), so that the first
    bounce carries the flux the lamp side says leaves the lamp and the balance closes; E_direct at
    the points is reported unscaled. Objects in the lamp's near field (near_objects: a patch wider
    than its distance to the lamp, where the centroid rule errs: -0.6 % on the luminaire's
    reflector) take the lines' flux each; the others share what the lines send to them by one
    factor, keeping the direct stage's split among them, which is within its accuracy, while the
    lines' split is quantised by their directions (the room at 128 directions: floor +6.6 %, table
    +4.7 %, walls -1.3 % against the direct stage at accuracy 0.02, its E_indirect then 1 % low
    against the path tracer). An emitter that reflects takes its light on its own patches from the
    lines themselves (Phi_e (A_i / A_e) f_ij from its patch i to its patch j).
    scales: {emitter name: {object name: factor}}."""
    pat, objs, n = s.pat, s.objs, s.n_pat
    phi_d = np.zeros(n)
    scales = {}
    for e in s.emit_idx:
        name, L = objs[e].name, lamp.lamps[e]
        phi_e = d.per_emitter[name][:n] * pat.areas[:n]
        near = near_objects(objs[e].mesh, pat, n, len(objs))
        others = [k for k in np.unique(pat.obj[:n]) if k != e]
        groups = [[k] for k in others if near[k]] + [[k for k in others if not near[k]]]
        scales[name] = {}
        for grp in groups:
            sel = np.isin(pat.obj[:n], grp)
            got, want = float(phi_e[sel].sum()), s.emitted[name] * float(sum(L.front[k] for k in grp))
            if grp and got > 0:
                phi_e[sel] *= want / got
                scales[name].update({objs[k].name: want / got for k in grp})
        if s.include[e]:
            own = np.nonzero(pat.obj[:n] == e)[0]
            flux = s.emitted[name] * L.areas / L.areas.sum()
            phi_e[own] = np.bincount(L.self_dst, weights=flux[L.self_src] * L.self_frac, minlength=len(own))
        phi_d += phi_e
    return phi_d, scales


def near_objects(lamp_mesh, pat, n, n_obj) -> np.ndarray:
    """(n_obj,) bool: objects with a patch wider (sqrt(2 area)) than NEAR_FIELD x its centroid's
    distance to the lamp's bounding sphere (the luminaire's reflector 4.1 and ballast; the room's
    and the office's surfaces at most 0.35: scripts in docs/benchmarks.md, speed-plan)."""
    c, r = bounding_sphere(lamp_mesh.corners.reshape(-1, 3))
    dist = np.maximum(np.linalg.norm(pat.centroids[:n] - c, axis=1) - r, 1e-300)
    wide = np.sqrt(2.0 * pat.areas[:n]) > NEAR_FIELD * dist
    return np.bincount(pat.obj[:n], weights=wide, minlength=n_obj) > 0
