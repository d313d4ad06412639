"""The scene solve with mirrors and covers (issue 21): luminaires whose parts are specular,
semi-specular or transmitting, in a room of Lambertian surfaces.

The driver comes here only when some object's material goes beyond Lambert
(Scene.has_optics); a scene without such materials never does, so its numbers stay those of the
seven stages alone, bit for bit, at the same cost.

1. Luminaires (luminaire_plan). Each emitter together with the objects beyond Lambert whose
   bounding spheres meet its own, or meet one of those (transitively), is a luminaire; every other
   object lying wholly within that luminaire's bounding sphere joins it (a ballast, a housing, a
   second lamp). An object beyond Lambert that belongs to no luminaire is refused with one line:
   mirrors and covers are modelled as parts of luminaires (a mirror on a wall of the room is not).
   Emitters with no such object stay plain emitters (the stages' own paths).
2. Per luminaire, its optics' forward balance (optics.flux_balance: lamp and unit rays from a
   low-discrepancy set, replicates for the errors): what each part absorbs, what leaves, each
   diffuse unit's radiosity B, the bare lamps' output, and the rays that leave.
3. The room. The stages run on the scene with every luminaire's parts as black blockers
   (reflectance 0; its emitters become occluders): light of the room that returns to a luminaire
   is absorbed there (decisions: what it absorbs so; its largest reflectance times that bounds the
   light not re-reflected).
4. Each luminaire's light at every result point outside it (optics_gather.point_light: equal-area
   caps toward its bounding sphere, continued through its mirrors and covers, the room's objects
   blocking) joins E_direct and so the first bounce; the cells per cap are chosen by a pilot for
   settings.accuracy. A luminaire's own receivers (its reflector) get, as E_direct, the light that
   arrives on their front sides in the forward balance (per triangle: what its rays bring, over
   its area; the replicates' spread is its error), plus the room's as E_indirect.
5. The balance. The luminaires' lamps add to the emitted flux and their parts' absorption to
   `absorbed`. The rays that leave a luminaire, continued into the room, give where its output goes:
   the back sides (and objects without patches) absorb their share, what meets nothing escapes; the
   front sides of the exchange's patches count it through E_direct at their centroids, as for plain
   lamps (the difference is in balance_error, its replicates' spread in balance_standard_error).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ...accuracy.estimate import ErrorEstimate
from ...core.errors import SolverError
from ...core.materials import Material
from ...core.mesh import bounding_sphere, make_patches
from ...core.pool import split_blocks
from ...core.scene import OPTICS_KEYS, Scene
from ...formfactors.raycast import build_bvh, cast
from ..optics import FluxBalance, Luminaire, Part, assemble, flux_balance, luminaire_geometry, luminaire_of
from ..optics_gather import PointLight, pixel_rms, point_light, refined_resolution, relative_rms, resolution_for
from .balance import balance_stage
from .direct import Direct, direct_stage
from .exchange import exchange_stage
from .gather import gather_stage
from .lamp_side import lamp_side_stage
from .membership import membership_stage
from .patches import patches_stage
from .results import scene_error_estimate, scene_result, surface

LAMP_RAYS = 1 << 15  # per replicate: the LOR's standard error on the downlight about 0.03 % (docs/optics.md)
UNIT_RAYS = 16  # per diffuse unit and replicate
REPLICATES = 4
PILOT_CELLS = 16  # cells across a cap in the pilot
PILOT_POINTS = 48  # points of the pilot, spread over the result points
FIXED_CELLS = 32  # without an accuracy
ACCURACY_SHARE = 0.8  # of settings.accuracy, for the cells' error (the rest: the pilot's spread)


@dataclass(frozen=True)
class LuminaireSpec:
    name: str  # its emitters' names, " + " between
    objects: tuple  # indices into scene.objects
    centre: np.ndarray
    radius: float


def _spheres(scene: Scene):
    return [bounding_sphere(o.mesh.vertices) for o in scene.objects]


def _components(n: int, edges) -> list:
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        parent[root(a)] = root(b)
    groups = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def luminaire_plan(scene: Scene) -> tuple:
    """The luminaires (module docstring, 1.); SolverError for an object beyond Lambert in none."""
    objs, sph = scene.objects, _spheres(scene)
    optical = [k for k, o in enumerate(objs) if not o.is_lambertian]
    lamps = [k for k, o in enumerate(objs) if o.role == "emitter"]
    nodes = sorted(set(optical) | set(lamps))
    meet = lambda a, b: float(np.linalg.norm(sph[a][0] - sph[b][0])) <= sph[a][1] + sph[b][1]
    edges = [(i, j) for i, a in enumerate(nodes) for j, b in enumerate(nodes) if i < j and (a in optical or b in optical) and meet(a, b)]
    specs, taken = [], set()
    for comp in _components(len(nodes), edges):
        members = [nodes[i] for i in comp]
        if not any(k in optical for k in members):
            continue
        if not any(k in lamps for k in members):
            k = next(k for k in members if k in optical)
            raise SolverError(f"object {objs[k].name!r}: a specular or transmitting surface that is part of no "
                              "luminaire (its bounding sphere meets no emitter's, nor a part's of one): the scene "
                              "solve models mirrors and covers in luminaires only (docs/optics.md)")
        c, r = bounding_sphere(np.concatenate([objs[k].mesh.vertices for k in members]))
        specs.append([members, c, r])
        taken.update(members)
    for sp in specs:
        c, r = sp[1], sp[2]
        for k, o in enumerate(objs):
            if k not in taken and (np.linalg.norm(o.mesh.vertices - c, axis=1) <= r * (1 + 1e-9)).all():
                sp[0].append(k)
                taken.add(k)
    return tuple(LuminaireSpec(" + ".join(objs[k].name for k in sorted(m) if objs[k].role == "emitter"),
                               tuple(sorted(m)), c, r) for m, c, r in specs)


def room_scene(scene: Scene, specs) -> Scene:
    """The scene the stages solve (module docstring, 3.): luminaire parts black, their emitters
    occluders."""
    member = {k for sp in specs for k in sp.objects}
    blank = {k: None for k in OPTICS_KEYS}
    objs = []
    for k, o in enumerate(scene.objects):
        if k in member:
            o = replace(o, role="occluder" if o.role == "emitter" else o.role, reflectance=0.0, flux_lm=None,
                        flux_w=None, exitance_w_m2=None, back=None, **blank)
        objs.append(o)
    return Scene(objects=objs, grids=scene.grids)


# ---------------------------------------------------------------------------------------------
# each luminaire: its forward balance, its light at points, where its output goes in the room


@dataclass(frozen=True)
class LuminaireRun:
    spec: LuminaireSpec
    lum: Luminaire
    flux: FluxBalance
    geo: object  # optics Geometry: the luminaire's parts, then the room's as black blockers
    room_obj: np.ndarray  # (T_room,) scene object of each room triangle in geo (after the luminaire's)
    emitted: float
    seconds: float


def _run_luminaire(scene: Scene, spec: LuminaireSpec) -> LuminaireRun:
    t0 = time.perf_counter()
    lum = luminaire_of(scene, spec.objects)
    geo, bare = luminaire_geometry(lum)
    fb = flux_balance(geo, lum.lamp_flux, LAMP_RAYS, UNIT_RAYS, REPLICATES, bare, detail=True)
    others = [k for k in range(len(scene.objects)) if k not in spec.objects]
    black = [Part(scene.objects[k].name, scene.objects[k].mesh, Material(), 0.0) for k in others]
    full = assemble(lum.parts + tuple(black)) if black else geo
    room_obj = np.concatenate([np.full(len(scene.objects[k].mesh.triangles), k) for k in others]) if others \
        else np.zeros(0, dtype=np.int64)
    return LuminaireRun(spec, lum, fb, full, room_obj, lum.lamp_flux, time.perf_counter() - t0)


class PointJob(NamedTuple):
    geo: object
    points: np.ndarray
    normals: np.ndarray
    centre: np.ndarray
    radius: float
    b_rep: np.ndarray
    n: int
    index0: int


def point_job(job: PointJob) -> PointLight:
    """A block of points' light from one luminaire (optics_gather.point_light)."""
    return point_light(job.geo, job.points, job.normals, job.centre, job.radius, job.b_rep, job.n,
                       index0=job.index0)


def _light_at(run: LuminaireRun, points, normals, n, workers, runner, stage):
    """PointLight at the points in blocks over the workers; yields (stage, done, total)."""
    e, pe, be, rays = np.zeros(len(points)), np.zeros(len(points)), np.zeros(len(points)), 0
    if not len(points):
        return PointLight(e, pe, be, 0)
    b = split_blocks(len(points), workers)
    jobs = [PointJob(run.geo, points[b[i]:b[i + 1]], normals[b[i]:b[i + 1]], run.spec.centre, run.spec.radius,
                     run.flux.radiosity, n, int(b[i])) for i in range(len(b) - 1)]
    done = 0
    for i, r in runner.run(point_job, jobs):
        sl = slice(b[i], b[i + 1])
        e[sl], pe[sl], be[sl] = r.e, r.pixel_error, r.b_error
        rays += r.rays
        done += sl.stop - sl.start
        yield stage, done, len(points)
    return PointLight(e, pe, be, rays)


def _cells(run: LuminaireRun, points, normals, accuracy, workers, runner):
    """(cells across a cap, the pilot's decision, the pilot's cells' error): a pilot at PILOT_CELLS on
    PILOT_POINTS of the points, extrapolated (optics_gather.resolution_for) to ACCURACY_SHARE x the
    accuracy."""
    if accuracy is None:
        return FIXED_CELLS, f"{FIXED_CELLS} (no accuracy given)", None
    idx = np.unique(np.linspace(0, len(points) - 1, min(PILOT_POINTS, len(points))).round().astype(np.int64))
    pilot = yield from _light_at(run, points[idx], normals[idx], PILOT_CELLS, workers, runner, "luminaire pilot")
    n = resolution_for(pilot, PILOT_CELLS, ACCURACY_SHARE * accuracy)
    rms = pixel_rms(pilot)
    return n, (f"{n} for accuracy {accuracy:g}: a pilot at {PILOT_CELLS} on {len(idx)} points estimated "
               f"{rms:.3g} (relative RMS of its cells' error), scaled as N^-1.5"), rms


def leaving_shares(run: LuminaireRun, n_obj: int):
    """Where the luminaire's output goes in the room, per replicate: fractions (R, n_obj) to each
    object's front side and to its back side, and (R,) to nothing (the leaving rays cast on the
    room's triangles, weighted by their flux)."""
    geo = run.geo
    n_lum = len(geo.part) - len(run.room_obj)
    room = geo.corners[n_lum:]
    bvh = build_bvh(room) if len(room) else None
    front, back, sky = [], [], []
    for bal, lv in zip(run.flux.balances, run.flux.leaving):
        flux = lv.flux(bal.out_flux, run.emitted)
        total = max(float(flux.sum()), 1e-300)
        f, bk = np.zeros(n_obj), np.zeros(n_obj)
        miss = np.ones(len(flux), dtype=bool)
        if bvh is not None and len(flux):
            h = cast(bvh, lv.origin, lv.direction)
            hit = h.hit
            t = h.triangle[hit]
            obj = run.room_obj[t]
            is_front = np.einsum("ij,ij->i", lv.direction[hit], geo.normals[n_lum + t]) < 0
            f = np.bincount(obj[is_front], weights=flux[hit][is_front], minlength=n_obj) / total
            bk = np.bincount(obj[~is_front], weights=flux[hit][~is_front], minlength=n_obj) / total
            miss = ~hit
        front.append(f)
        back.append(bk)
        sky.append(float(flux[miss].sum()) / total)
    return np.array(front), np.array(back), np.array(sky)


# ---------------------------------------------------------------------------------------------
# the whole solve


@dataclass(frozen=True)
class LuminaireLight:
    """One luminaire's light: at the room's result points (E_direct's share) and at its own
    receivers' patches, with the error estimate and the cells used."""

    at_points: np.ndarray  # (P,) at setup.all_pts (0 on its own parts)
    own: dict  # exchange patch index -> (E from it, standard error): its own receivers
    estimate: dict
    cells: int
    decision: str
    rays: int
    warnings: tuple = ()


def _luminaire_light(run: LuminaireRun, s, settings, workers, runner):
    """E from one luminaire at every result point not on it, and at its own receivers' patches."""
    own_obj = np.isin(s.pat.obj[:s.n_pat], run.spec.objects)
    outside = np.concatenate([~own_obj, np.ones(len(s.all_pts) - s.n_pat, dtype=bool)])
    pts, nrm = s.all_pts[outside], s.all_nrm[outside]
    at = np.zeros(len(s.all_pts))
    n, why, est, rays, warn = 0, "no result point outside the luminaire", None, 0, ()
    if len(pts):
        n, why, pilot_rms = yield from _cells(run, pts, nrm, settings.accuracy, workers, runner)
        light = yield from _light_at(run, pts, nrm, n, workers, runner, "luminaire light")
        n2 = None if pilot_rms is None else refined_resolution(PILOT_CELLS, pilot_rms, n, pixel_rms(light),
                                                                 ACCURACY_SHARE * settings.accuracy)
        if n2 is not None:  # the pilot's N^-1.5 was optimistic: again at the measured rate
            why += f"; its estimate {pixel_rms(light):.3g} at {n} missed, so {n2} at the rate measured from the pilot"
            n, light = n2, (yield from _light_at(run, pts, nrm, n2, workers, runner, "luminaire light"))
        at[outside] = light.e
        rms, mx = relative_rms(light)
        if settings.accuracy is not None and rms > settings.accuracy:
            warn = (f"luminaire {run.spec.name}: the accuracy {settings.accuracy:g} is not met on the light it "
                    f"sends to the result points: estimated relative RMS {rms:.3g} at {n} cells across a cap "
                    f"(cells' part {pixel_rms(light):.3g}; the rest the forward balance's replicates)",)
        rays = light.rays
        est = ErrorEstimate(rms, mx, f"{run.spec.name}: cells' error from the caps' checkerboard halves and the "
                            f"replicates' B, relative RMS over the points it lights ({n} cells across a cap)").as_dict()
    else:
        est = ErrorEstimate(0.0, 0.0, f"{run.spec.name}: lights no result point outside it").as_dict()
    own = _own_light(run, s)
    return LuminaireLight(at, own, est, n, why, rays, warn)


def _own_light(run: LuminaireRun, s) -> dict:
    """{exchange patch: (E, its standard error)} on the luminaire's own receivers: the forward
    balance's arrivals on each triangle's front side over its area (module docstring, 4.)."""
    inc = np.stack([x[:, 1] for x in run.flux.incident])  # (R, T) flux on the front sides
    e_tri = inc / run.geo.areas[None, :inc.shape[1]]
    mean, se = e_tri.mean(0), e_tri.std(0, ddof=1) / math.sqrt(len(e_tri))
    out, first = {}, 0
    for k in run.spec.objects:
        o = s.objs[k]
        if o.role == "receiver":
            parent = make_patches(o.mesh, o.patch_size_m).parent + first
            sel = np.nonzero(s.pat.obj[:s.n_pat] == k)[0]
            out.update({int(j): (float(mean[t]), float(se[t])) for j, t in zip(sel, parent)})
        first += len(o.mesh.triangles)
    return out


def optical_scene_steps(scene: Scene, settings, workers, runner, t0):
    """The scene solve with luminaires (module docstring): yields (stage, done, total), returns the
    SceneResult."""
    specs = luminaire_plan(scene)
    runs = []
    for i, sp in enumerate(specs):
        yield "luminaire", i, len(specs)
        runs.append(_run_luminaire(scene, sp))
    yield "luminaire", len(specs), len(specs)
    room = room_scene(scene, specs)
    s = patches_stage(room, settings)
    lamps = {r.spec.name: r.emitted for r in runs}
    s = replace(s, emitted={**s.emitted, **lamps}, total_emitted=s.total_emitted + sum(lamps.values()))
    d = yield from direct_stage(s, settings, workers, runner)
    lights = []
    for r in runs:
        lights.append((yield from _luminaire_light(r, s, settings, workers, runner)))
    d = Direct(e_dir=d.e_dir + sum(li.at_points for li in lights), per_emitter={**d.per_emitter, **{
        r.spec.name: li.at_points for r, li in zip(runs, lights)}}, estimates={**d.estimates, **{
            r.spec.name: li.estimate for r, li in zip(runs, lights)}}, decisions=d.decisions, patch_estimates={
                **d.patch_estimates, **{r.spec.name: li.estimate for r, li in zip(runs, lights)}})
    lamp = yield from lamp_side_stage(s, d, workers, runner)
    m = membership_stage(s, d, lamp, settings)
    x = yield from exchange_stage(s, d, m, lamp, settings, workers, runner)
    g = yield from gather_stage(s, d, m, x, settings, workers, runner)
    b = _with_luminaires(balance_stage(s, m, lamp, x), s, m, lamp, x, runs)
    res = scene_result(scene, s, d, m, lamp, x, g, b, seconds=0.0)
    _own_receivers(res, s, d, g, runs, lights)
    res.decisions["luminaires"] = {r.spec.name: _decision(r, li, s) for r, li in zip(runs, lights)}
    res.seconds = time.perf_counter() - t0
    return res


def _plain_bare(s, lamp) -> float:
    """The plain emitters' bare-lamp flux, as balance.py defines it: sum_e Phi_e (1 - F_e) /
    (1 - rho_e F_e), F_e the lamp's self fraction (the geometric series of its own interreflections)."""
    bare = 0.0
    for e in s.emit_idx:
        L = lamp.lamps[e]
        f_self = float(L.front[e] + L.back[e])
        rho = s.objs[e].reflectance if s.indirect else 0.0
        bare += s.emitted[s.objs[e].name] * (1.0 - f_self) / (1.0 - rho * f_self)
    return bare


def _with_luminaires(b, s, m, lamp, x, runs):
    """The stages' Balance with the luminaires' terms (module docstring, 5.)."""
    absorbed = dict(b.absorbed)
    n_obj = len(s.objs)
    counted = np.zeros(n_obj, dtype=bool)
    counted[np.unique(m.pat.obj[:s.n_pat])] = True  # front sides counted at patches (E_direct)
    escaped, var, bare, room_back = b.escaped, b.standard_error ** 2, _plain_bare(s, lamp), 0.0
    for r in runs:
        for part, a in zip(r.lum.parts, r.flux.absorbed):
            absorbed[part.name] += float(a)
        out = r.flux.escaped  # (R,) flux that leaves
        front, back, sky = leaving_shares(r, n_obj)
        for k, o in enumerate(s.objs):
            absorbed[o.name] += float(np.mean(out * back[:, k]))
            if not counted[k]:
                absorbed[o.name] += float(np.mean(out * front[:, k]))
        escaped += float(np.mean(out * sky))
        at_patches = out * front[:, counted].sum(1)
        var += float(at_patches.var(ddof=1) / len(at_patches)) if len(at_patches) > 1 else 0.0
        bare += float(r.flux.bare_escaped.mean())
        room_back += float(np.mean(out * back.sum(1)))
    balance_error = s.total_emitted - sum(absorbed.values()) - escaped - x.residual
    dec = {**b.decisions, "luminaires_output_on_back_sides": room_back}
    return replace(b, absorbed=absorbed, escaped=escaped, balance_error=balance_error, standard_error=math.sqrt(var),
                   light_output_ratio=escaped / bare if bare > 0 else 0.0,
                   escaped_over_emitted=escaped / s.total_emitted, decisions=dec)


def _own_receivers(res, s, d, g, runs, lights):
    """A luminaire's receivers (its reflector): E_direct gets the light they receive from it."""
    own = {}
    for li in lights:
        own.update(li.own)
    if not own:
        return
    pat = s.pat
    for i, sr in enumerate(res.receivers):
        k = next(j for j, o in enumerate(s.objs) if o.name == sr.name)
        sel = np.nonzero(pat.obj[:s.n_pat] == k)[0]
        if not any(int(j) in own for j in sel):
            continue
        ed = d.e_dir[sel] + np.array([own.get(int(j), (0.0, 0.0))[0] for j in sel])
        res.receivers[i] = surface(sr.name, sr.points, sr.normals, sr.areas, ed, g.e_patches[sel])
    res.error_estimate = scene_error_estimate(d.estimates, d.per_emitter, res.receivers + res.grids, res.residual_flux,
                                              s.total_emitted)


def _own_rms(own: dict) -> float:
    rel = [se / e for e, se in own.values() if e > 0]
    return float(np.sqrt(np.mean(np.square(rel)))) if rel else 0.0


def _decision(r: LuminaireRun, li: LuminaireLight, s) -> dict:
    fb = r.flux
    parts = [p.name for p in r.lum.parts]
    reflects = max(max(p.material.front.reflectance + float(p.material.front.specular_at(1.0)),
                       p.material.back.reflectance + float(p.material.back.specular_at(1.0))) for p in r.lum.parts)
    return {
        "parts": parts, "centre_m": r.spec.centre.tolist(), "radius_m": r.spec.radius,
        "optics": (f"forward balance: {LAMP_RAYS} lamp rays and {UNIT_RAYS} per diffuse unit x {REPLICATES} "
                   f"replicates ({fb.rays} rays, {r.seconds:.1f} s)"),
        "flux_out": float(fb.escaped.mean()), "flux_out_se": float(fb.escaped.std(ddof=1) / math.sqrt(len(fb.escaped))),
        "light_output_ratio": float(fb.lor.mean()), "bare_flux_out": float(fb.bare_escaped.mean()),
        "absorbed_in_luminaire": {n: float(a) for n, a in zip(parts, fb.absorbed)},
        "cells": li.decision, "rays": li.rays, "error_estimate": li.estimate,
        **({"warnings": list(li.warnings)} if li.warnings else {}),
        "own_receivers": (f"{len(li.own)} patches: the forward balance's arrivals (relative standard error, RMS "
                          f"{_own_rms(li.own):.3g})" if li.own else "none"),
        "room_light": (f"the room's light reaching it is absorbed (its parts are black in the exchange); at most "
                       f"{reflects:.3g} x that would have been re-reflected"),
    }
