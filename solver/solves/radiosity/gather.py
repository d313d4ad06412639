"""Stage 6, gather: E_indirect at the receiver patches and the grid points.

A final gather E_indirect(x) = sum_j B_j F(x -> j), B_j = rho_j (E_direct_j + E_indirect_j) the
patches' radiosity, by the same kind of row as the exchange (the stored rows where there are, item
buffers elsewhere): smooth per point, while the shooting's fluxes stay the balance. When the
exchange ran on a coarser level (levels.py), the receivers' patches gather from that level's patches
and radiosity (its lamps that only absorb as their stand-ins) and the grid points from the reported
patches' (the shot reconstructed on them). Light
re-reflected by a lamp (rho > 0) counts as indirect. Small bright patches (bright_objects: an
occluder or emitter that reflects, seen by the median result point in fewer exchange-hemicube pixels
than BRIGHT_MAX_PIXELS) are gathered first in pixels, to size their share of E, then, when that share
matters, by focused views as a lamp of their radiosity (bright_gather; docs/radiosity.md 4.2: a
ballast's few pixels made a ripple of 2.7 % of E). Yields ("final gather", ...), ("bright gather", ...).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from ...core.constants import DEFAULT_TOLERANCE, TOLERANCE_RANGE
from ...core.geometry import can_block, facing, sphere_factors
from ...core.mesh import Mesh, bounding_sphere
from ...core.pool import split_blocks
from ...formfactors.itembuffer import chunk_size, object_rows
from ...accuracy.settings import resolve_accuracy
from ...formfactors.context import build_context, welded
from .direct import direct_job, direct_jobs, patch_accuracy

BRIGHT_MAX_PIXELS = 64
# the receivers' patches' gather from a coarser level: half the exchange's 64, in the patches' looser share of
# the budget (direct.PATCH_ACCURACY_FACTOR x the accuracy). On blend_scenes/room it differs from 64 by 0.58 %
# RMS of E over the 9,444 patches (5.5 % max, at the table's edges) at half the time; 16 would differ by 1.0 %.
# With it the patches are 0.96 % RMS from the fine exchange's (docs/radiosity.md, step 6)
LEVEL_GATHER_RESOLUTION = 32
# ... and half that, 16, when the patches' accuracy is LEVEL_GATHER_LOOSE or looser: on the room it differs from 32
# by 1.2 % RMS of E over the patches (10 % on one), within their 4 % at tolerance 0.01 (about 0.6 s less there)
LEVEL_GATHER_LOOSE = 0.04
# ... without the lamps that only absorb where what they can hide is at most this x the patches' accuracy of
# E_direct (a bound on the change, which adds to the patch's error beside its direct light's estimate)
LEVEL_LAMP_SHARE = 0.25
BRIGHT_PART = 0.1  # an object's bright patches: radiosity >= this x its brightest (the rest err like any)
BRIGHT_MIN_SHARE = 0.1  # ... gathered by focused views when their RMS share of E >= this x the accuracy
BRIGHT_ACCURACY_SHARE = 0.5  # their error may add this fraction of the scene's accuracy to E's


class GatherJob(NamedTuple):
    points: np.ndarray  # (R, 3) offset
    normals: np.ndarray
    targets: object  # itembuffer.Targets of the exchange patches
    cull: np.ndarray  # (T,)
    obj: np.ndarray  # (T,)
    n_obj: int
    n: int  # hemicube resolution
    analytic: bool
    b: np.ndarray  # (T,) or (T, m) radiosities gathered


@dataclass(frozen=True)
class Gather:
    radiosity: np.ndarray  # (n_ex,) B per exchange patch (front side, reflected light only)
    e_patches: np.ndarray  # (n_ex,) E_indirect at the receiver patches (0 elsewhere)
    e_grids: list  # per grid (G,) E_indirect; empty: not gathered (zeros)
    decisions: dict  # the bright gather's, per object ({}: none)
    receivers_gather: dict  # the receivers' patches' gather from a level (_level_gather; {}: none)


def gather_job(job: GatherJob) -> np.ndarray:
    """Indirect irradiance at points: sum_j F(x -> j) B_j (front sides only); b (N,) or (N, m)."""
    points, normals, ctx, cull, obj, n_obj, n, analytic, b = job
    out = np.empty((len(points),) + np.shape(b)[1:])
    size = chunk_size(ctx.n_emit, analytic)
    for s in range(0, len(points), size):
        f, _ = object_rows(points[s:s + size], normals[s:s + size], ctx, cull, obj, n_obj, n, analytic)
        out[s:s + size] = f @ b
    return out


def gather_stage(s, d, m, x, settings, workers, runner):
    """Stage 6 (module docstring); d, m, x: Direct, Members, Exchange. Yields progress, returns Gather."""
    pat, n_pat = m.pat, s.n_pat
    bvals = pat.rho * (m.phi_d + x.shot.received) / pat.areas
    recv_obj = [k for k, o in enumerate(s.objs) if o.role == "receiver"]
    recv_idx = np.nonzero(np.isin(pat.obj[:n_pat], recv_obj))[0]
    e_ind_pat = np.zeros(m.n_ex)
    e_ind_grid, dec, lv_dec = [], {}, {}
    if s.indirect and bvals.any() and x.rows is not None:
        level = x.level_gather is not None  # a coarser level ran: the receivers gather from it
        at = recv_idx[:0] if level else recv_idx
        e_ind, dec = yield from _final_gather(s, m, d.e_dir, x.rows, bvals, at, settings, workers, runner,
                                              x.grid_indirect)
        e_ind_pat[at] = e_ind[:len(at)]
        if level:
            acc = patch_accuracy(s, settings) or settings.accuracy or DEFAULT_TOLERANCE
            e_ind_pat[recv_idx], lv_dec = yield from _level_gather(m, x, d.e_dir, recv_idx, acc, workers, runner)
        k = len(at)
        for g in s.grids:
            e_ind_grid.append(e_ind[k:k + len(g.points)])
            k += len(g.points)
    return Gather(radiosity=bvals, e_patches=e_ind_pat, e_grids=e_ind_grid, decisions=dec, receivers_gather=lv_dec)


def _level_gather(m, x, e_dir, recv_idx, accuracy, workers, runner):
    """E_indirect at the receivers' patches recv_idx when the exchange ran on a coarser level: a final
    gather from the level's patches and radiosity (x.level_gather, level_gather_jobs). Smooth per
    point like the fine final gather; a level's received flux per patch would carry the hemicube's
    pixel aliasing of its few bright shooters (tens of % per patch on the room's floor). Yields
    progress; returns (E_indirect (len(recv_idx),), decisions)."""
    rows = x.rows
    return (yield from level_gather_at(x.level_gather, m.p_off[recv_idx], m.pat.normals[recv_idx], e_dir[recv_idx],
                                       accuracy, rows.n_obj, rows.analytic, workers, runner))


def level_gather_at(lg, pts, nrm, e_dir, accuracy, n_obj, analytic, workers, runner):
    """E_indirect at points pts (normals nrm, E_direct e_dir) from a level's LevelGather lg, at
    LEVEL_GATHER_RESOLUTION (half that from an accuracy of LEVEL_GATHER_LOOSE): the receivers'
    patches' gather, and the pilot's probe at a sample of them (exchange._PatchProbe). A lamp that
    only absorbs is a black occluder here: a point whose bound on what the lamps can hide (their
    spheres' factors x the largest radiosity, core/geometry.sphere_factors) is within
    LEVEL_LAMP_SHARE x accuracy of its E_direct gathers without them (lg.bare). Yields progress;
    returns (E_indirect (len(pts),), decisions)."""
    res = LEVEL_GATHER_RESOLUTION // (2 if accuracy >= LEVEL_GATHER_LOOSE else 1)
    bare = np.zeros(len(pts), bool)
    if lg.bare is not None:
        hide = sum(sphere_factors(pts, nrm, c, r) for c, r in lg.spheres) * float(lg.b.max(initial=0.0))
        bare = hide <= LEVEL_LAMP_SHARE * accuracy * e_dir
    parts = [(np.nonzero(~bare)[0], lg)] + ([(np.nonzero(bare)[0], lg.bare)] if bare.any() else [])
    jobs, where = [], []
    for idx, tg in parts:
        bl = split_blocks(len(idx), workers)
        for i in range(len(bl) - 1):
            sel = idx[bl[i]:bl[i + 1]]
            jobs.append(GatherJob(pts[sel], nrm[sel], tg.targets, tg.cull, tg.obj, n_obj, res, analytic, tg.b))
            where.append(sel)
    out, done = np.zeros(len(pts)), 0
    for i, e in runner.run(gather_job, jobs):
        out[where[i]] = e
        done += len(where[i])
        yield "final gather", done, len(pts)
    dec = {"patches": int(len(pts)), "without_lamps": int(bare.sum()), "resolution": res,
           "rule": (f"the lamps that only absorb are left out where the bound on what they hide (their spheres' "
                    f"factors x the largest radiosity) is at most {LEVEL_LAMP_SHARE:g} x accuracy {accuracy:g} of "
                    "the patch's E_direct")}
    return out, dec


def _final_gather(s, m, e_dir, rows, bvals, recv_idx, settings, workers, runner, known=None):
    """E_indirect at the receiver patches recv_idx, then the grids' points: sum_j F(x -> j) B_j in
    hemicube pixels (the stored rows where there are, item buffers elsewhere), except small bright
    patches (bright_objects), whose share is gathered first in pixels, to size the accuracy, then by
    focused views (bright_gather). known: the grid points' E_indirect already gathered from the same
    radiosity, rows and resolution (the levels' last probe, exchange.py), taken when no bright
    patches are split off. Yields progress; returns (E_indirect, bright decisions)."""
    pat, n_ex = m.pat, m.n_ex
    gp = np.concatenate([m.p_off[recv_idx]] + s.grid_pts)
    gn = np.concatenate([pat.normals[recv_idx]] + [g.normals for g in s.grids])
    bright = bright_objects(s.objs, pat, bvals, gp, rows.resolution) \
        if settings.bright_gather and not rows.analytic else {}
    chosen = [k for k, dk in bright.items() if dk["use"]]
    cols = np.zeros((n_ex, 1 + len(chosen)))
    cols[:, 0] = bvals
    for c, k in enumerate(chosen):
        sel = bright[k]["patches"]
        cols[sel, 0], cols[sel, c + 1] = 0.0, bvals[sel]
    e = np.zeros((len(gp), cols.shape[1]))
    e[:len(recv_idx)], have = _stored_gather(rows, cols, recv_idx, n_ex)
    reuse = known is not None and not chosen
    if reuse:
        e[len(recv_idx):, 0] = known
    last = len(recv_idx) if reuse else len(gp)  # the grid points to gather: none when reused
    need = np.concatenate([np.nonzero(~have)[0], np.arange(len(recv_idx), last)])
    b = split_blocks(len(need), workers)
    jobs = [GatherJob(gp[need[b[i]:b[i + 1]]], gn[need[b[i]:b[i + 1]]], rows.targets, rows.cull, pat.obj,
                      rows.n_obj, rows.resolution, rows.analytic, cols) for i in range(len(b) - 1)] if len(need) else []
    for i, res in runner.run(gather_job, jobs):
        e[need[b[i]:b[i + 1]]] = res
        yield "final gather", int(b[i + 1]), len(need)
    e_pts = np.concatenate([e_dir[recv_idx], e_dir[s.n_pat:]])
    for c, k in enumerate(chosen):
        yield from _focused(s, m, k, c, bright[k], e, e_pts, bvals, gp, gn, settings, workers, runner)
    out = {s.objs[k].name: {key: v for key, v in dk.items() if key not in ("patches", "use")}
           for k, dk in bright.items()}
    return e.sum(1), out


def _focused(s, m, k, c, dk, e, e_pts, bvals, gp, gn, settings, workers, runner):
    """Object k's bright patches (column c + 1 of e): their RMS share of E from the pixels; when it
    matters, e[:, c + 1] gathered again by focused views (bright_gather). Updates e and dk."""
    acc = settings.accuracy or DEFAULT_TOLERANCE
    # their own relative error r adds r x s_i to point i's, s_i their share of E there (measured
    # in pixels): the accuracy over the RMS share meets it in the RMS over the points
    tot = e_pts + e.sum(1)
    s_i = e[tot > 0, c + 1] / tot[tot > 0]  # (points lit by nothing have no share)
    share = float(np.sqrt(np.mean(s_i ** 2))) if len(s_i) else 0.0
    dk["share_of_e"] = share
    if share < BRIGHT_MIN_SHARE * acc:
        dk["gather"] = f"hemicube pixels: RMS share of E {share:.2g} < {BRIGHT_MIN_SHARE:g} x accuracy"
        return
    acc_k = min(TOLERANCE_RANGE[1], BRIGHT_ACCURACY_SHARE * acc / share)
    pixels_mean = float(e[:, c + 1].mean())
    e[:, c + 1], more = yield from bright_gather(s.objs[k], s.objs, k, dk["patches"], m.pat, bvals, gp, gn, acc_k,
                                                 s.d_off, workers, runner)
    dk.update(more, gather="focused views (as the direct stage)", accuracy=acc_k, mean_in_pixels=pixels_mean,
              mean_focused=float(e[:, c + 1].mean()))


def _stored_gather(rows, cols, recv_idx, n_ex):
    """(values (len(recv_idx), m) from the stored rows of receiver patches, mask of those found)."""
    pos = np.full(n_ex, -1)
    pos[recv_idx] = np.arange(len(recv_idx))
    out = np.zeros((len(recv_idx), cols.shape[1]))
    have = np.zeros(len(recv_idx), dtype=bool)
    for i, blk in rows.blocks.items():
        ids = rows.shooters[rows.bounds[i]:rows.bounds[i + 1]]
        keep = pos[ids] >= 0
        if not keep.any():
            continue
        rid = np.repeat(np.arange(len(ids)), blk.lengths)
        for c in range(cols.shape[1]):
            out[pos[ids[keep]], c] = np.bincount(rid, weights=blk.data * cols[blk.cols, c], minlength=len(ids))[keep]
        have[pos[ids[keep]]] = True
    return out, have


def bright_objects(objs, pat, bvals, points, n: int) -> dict:
    """{object index: decision} of the candidates for the focused gather of small bright patches:
    occluders and emitters (receivers stay in the hemicube gather: points lie on them), their
    patches of radiosity >= BRIGHT_PART x the object's brightest (a ballast's underside lit by the
    lamp it touches, not its dim top), seen in at most BRIGHT_MAX_PIXELS exchange-hemicube pixels
    by the median point: their bounding sphere covers about pi (r/d)^2 sr, a pixel at the
    hemicube's centre (2/n)^2 sr (Cohen & Greenberg 1985), so pi n^2 (r/d)^2 / 4 pixels.
    `patches` lists them; _final_gather then measures their share of E."""
    out = {}
    for k, o in enumerate(objs):
        own = pat.obj == k
        if o.role == "receiver" or not len(points) or not (bvals[own] > 0).any():
            continue
        sel = np.nonzero(own & (bvals >= BRIGHT_PART * bvals[own].max()))[0]
        c, r = bounding_sphere(pat.corners[sel].reshape(-1, 3))
        d = np.maximum(np.linalg.norm(points - c, axis=1), r)
        pixels = float(np.median(np.pi * n * n * (r / d) ** 2 / 4))
        out[k] = {"bright_patches": int(len(sel)), "of_patches": int(own.sum()), "median_pixels": pixels,
                  "use": pixels <= BRIGHT_MAX_PIXELS, "patches": sel}
        if not out[k]["use"]:
            out[k]["gather"] = f"hemicube pixels: seen in {pixels:.3g} > {BRIGHT_MAX_PIXELS} pixels"
    return out


def _mesh_of(corners, name: str) -> Mesh:
    """A Mesh of triangles given by their corners (T, 3, 3), identical corners shared, order kept."""
    return Mesh(*welded(corners), name=name)


def bright_gather(o, objs, k, sel, pat, bvals, points, normals, accuracy, d_off, workers, runner):
    """The light of object k's bright patches `sel` at the points: those patches as an emitter of
    their radiosity (patch_exitance), the object's other patches and every other object that can
    block as occluders, method and resolution resolved once at `accuracy` (as a lamp in the direct
    stage: the lamp in front of a ballast). Yields ("bright gather", done, total); returns
    (E, decisions)."""
    mesh = _mesh_of(pat.corners[sel], o.name)
    e = np.zeros(len(points))
    idx = np.nonzero(facing(points, normals, pat.corners[sel]))[0]
    if not len(idx):
        return e, {"occluders": [], "method": "none: no point faces the patches", "points": 0}
    rest = np.setdiff1d(np.nonzero(pat.obj == k)[0], sel)
    own = [SimpleNamespace(name=o.name, mesh=_mesh_of(pat.corners[rest], o.name))] if len(rest) else []
    rel = np.concatenate([mesh.vertices, points[idx]])
    blockers = [b for b in own + [objs[j] for j in range(len(objs)) if j != k]
                if can_block(b.mesh, rel, 0.5 * d_off)]
    ctx = build_context(mesh, [b.mesh for b in blockers])
    m = bvals[sel]
    method, res, near_res, est, _ = resolve_accuracy(ctx, points[idx], normals[idx], n_occluders=len(blockers),
                                                     method="auto", resolution=None, exitance=m, tolerance=accuracy)
    kw = dict(patch_exitance=m, method=method, resolution=res, near_resolution=near_res, error_estimate=est)
    jobs, groups = direct_jobs(SimpleNamespace(mesh=mesh), blockers, points[idx], normals[idx], kw, workers)
    done = len(points) - len(idx)
    for i, r in runner.run(direct_job, jobs):
        e[idx[groups[i]]] = r.irradiance
        done += len(r.irradiance)
        yield "bright gather", done, len(points)
    return e, {"occluders": [b.name for b in blockers], "method": f"{method} {res}", "error_estimate": est,
               "points": int(len(idx)), "points_facing_away": int(len(points) - len(idx))}
