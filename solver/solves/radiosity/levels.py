"""Exchange levels: the exchange on coarser patches than the ones reported, chosen by the budget.

    lv = coarse_level(s, factor)     # Level: coarse patches of every stage-1 object, fine -> coarse
    e_fine = reconstruct(lv, s, e_coarse)  # E_indirect at the fine patches from the coarse solution

The indirect light at a point integrates the radiosity of many patches, so the exchange needs far
less resolution than what is reported (hierarchical radiosity, Hanrahan, Salzman & Aupperle 1991;
clustering, Smits, Arvo & Greenberg 1994). A level cuts every object that has a patch size into
patches `factor` times as large (make_patches on the same mesh, so each fine patch lies in the
coarse patch that holds its centroid: its cluster); objects cut into their own triangles (lamps, a
ballast) stay as they are. The exchange shoots between the coarse patches, each cluster's direct flux
the sum of its fine patches'; what a cluster receives goes back to its fine patches (reconstruct: the
cluster's irradiance plus its in-plane gradient, fitted by least squares to its neighbours on the
same plane, clamped to their range, then rescaled so that the cluster's flux is kept exactly).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...core.mesh import make_patches
from .patches import ExchangePatches

FACTORS = (2, 3, 4, 6, 8, 12, 16)  # coarse patch size over the objects' own, coarsest last
LEVEL_MIN_SHOOTERS = 200  # the coarsest level tried has at least this many shooting patches
EXCHANGE_SHARE = 0.6  # the exchange's share of the accuracy (budget: 0.6^2 + 0.6^2 + 0.5^2 < 1)
LEVEL = None  # None: the search (level_factors, the default); 1: off, the exchange on the reported patches;
# another factor: that level alone (bench/room.py --levels)
# the order p of the exchange's error in the patch size h, for the Richardson estimate of the finer of two
# levels, err(h2) = diff x h2^p / (h1^p - h2^p): 1. Piecewise-constant radiosity is first order where the
# radiosity has steep gradients (Cohen & Wallace 1993, "Radiosity and Realistic Image Synthesis", ch. 6),
# and the levels' errors measured against the fine exchange fit it: the cube of tests/test_levels.py (grid
# points, factors 4 / 3 / 2: 0.38 / 0.30 / 0.15 % RMS, where p = 2 would estimate 0.11 % at factor 3) and
# the office (factor 6: 0.30 %, p = 1 estimates 0.39 %, p = 2 0.17 %). Where the radiosity is smooth it is
# second order and p = 1 over-estimates (the room: 0.38 % estimated at factor 4, 0.12 % measured)
ORDER = 1.0
MIN_SIZE_STEP = 1.7  # successive levels differ at least this much in effective patch size: the difference is
# then mostly the coarser level's error, not the per-level noise (the hemicube's pixel aliasing, about 0.1-0.2 %
# at the room's grid points whatever the level), and p = 1's factor h2 / (h1 - h2) is at most 1.43
SEARCH_COST = 0.5  # the search runs when its coarse levels' rows are at most this x the reported patches' rows
PILOT_COST = 0.2  # without grid points: the pilot's two levels' rows at most this x the reported patches' rows
PROBE_PATCHES = 256  # without grid points: the levels are compared at this many receivers' patches (a seeded sample)
NEIGHBOURS_REACH = 2.5  # neighbours of a cluster: centroids within this x its patch size, same plane
CHUNK = 256  # clusters fitted at once (against every cluster of their plane)


@dataclass(frozen=True)
class Level:
    factor: int
    pat: ExchangePatches  # the coarse patches of the stage-1 objects
    cluster: np.ndarray  # (n_pat,) coarse patch of each fine patch
    size_m: np.ndarray  # (n_coarse,) the patch size used per coarse patch (reach of its neighbours)
    effective_size_m: float  # sqrt(area / patches) over the coarsened objects (Richardson's h)


def effective_size(s, factor: int) -> float:
    """sqrt(area / number of patches) over the objects a level coarsens (a patch size, not a lamp):
    the h of the Richardson estimate. make_patches keeps at least one patch per mesh triangle, so at
    coarse factors h stops growing with the factor; the effective size says what a level changes."""
    area, n = 0.0, 0
    for k, o in enumerate(s.objs):
        if s.include[k] and o.patch_size_m is not None and o.role != "emitter":
            c = make_patches(o.mesh, o.patch_size_m * factor)
            area += float(c.areas.sum())
            n += len(c)
    return float(np.sqrt(area / n)) if n else 0.0


def richardson(diff: float, h_coarse: float, h_fine: float) -> float:
    """The finer level's error from two levels' difference (ORDER): diff x h2^p / (h1^p - h2^p)."""
    hp1, hp2 = h_coarse ** ORDER, h_fine ** ORDER
    return float(diff * hp2 / (hp1 - hp2)) if hp1 > hp2 else float("inf")


def coarse_level(s, factor: int) -> Level:
    """The Level of `factor` (module docstring) for the patches stage's Setup s."""
    parts, cluster, sizes, start_f, start_c, area_c, n_c = [], [], [], 0, 0, 0.0, 0
    for k, o in enumerate(s.objs):
        if not s.include[k]:
            continue
        n_fine = int((s.pat.obj == k).sum())
        if o.patch_size_m is None or o.role == "emitter":  # own triangles, or a lamp's (lamp_side.py)
            c = make_patches(o.mesh, o.patch_size_m)
            own = np.arange(n_fine)
            size = np.sqrt(2.0 * c.areas)
        else:
            h = o.patch_size_m * factor
            c = make_patches(o.mesh, h)
            own = _locate(o.mesh, s.pat.centroids[start_f:start_f + n_fine], _fine_parents(o), c, h)
            size = np.full(len(c), h)
            area_c, n_c = area_c + float(c.areas.sum()), n_c + len(c)  # effective_size's, from these patches
        parts.append((c.centroids, c.normals, c.areas, c.corners, np.full(len(c), k), np.full(len(c), s.rho_eff[k])))
        cluster.append(own + start_c)
        sizes.append(size)
        start_f += n_fine
        start_c += len(c)
    pat = ExchangePatches(*(np.concatenate([q[i] for q in parts]) for i in range(6)))
    return Level(factor=factor, pat=pat, cluster=np.concatenate(cluster), size_m=np.concatenate(sizes),
                 effective_size_m=float(np.sqrt(area_c / n_c)) if n_c else 0.0)


def level_factors(s, m, settings, forced=None) -> tuple:
    """(the factors the exchange runs, coarse to fine, 1 last: the reported patches; why), or ([], why)
    for the reported patches alone: without an accuracy, when no object has a patch size to coarsen,
    when even the first factor leaves fewer than LEVEL_MIN_SHOOTERS shooting patches, or when the
    levels' rows would outnumber the reported patches' (the search would cost more than it can save:
    a scene whose shooting patches are mostly lamps' and occluders' own triangles). Without grid points,
    the pilot (_pilot). forced: LEVEL."""
    if forced is not None:
        return ([], "off (levels.LEVEL = 1)") if forced == 1 else ([forced], f"forced: factor {forced}")
    if settings.accuracy is None or not any(s.include[k] and o.patch_size_m is not None and o.role != "emitter"
                                            for k, o in enumerate(s.objs)):
        return [], "not used: no accuracy asked, or no object with a patch size to coarsen"
    ok = [f for f in FACTORS if _shooters(s, f) >= LEVEL_MIN_SHOOTERS]
    if not ok:
        return [], f"not used: every coarser level has fewer than {LEVEL_MIN_SHOOTERS} shooting patches"
    out, h_prev = [], float("inf")
    for f in [f for f in reversed(FACTORS) if f <= max(ok)]:  # coarse to fine, each a real step in h
        h = effective_size(s, f)
        if h * MIN_SIZE_STEP <= h_prev:
            out.append(f)
            h_prev = h
    if out and effective_size(s, 1) * MIN_SIZE_STEP > h_prev:  # the finest is too near the reported patches
        out.pop()
    if not out:
        return [], "not used: no coarser level is a step in patch size"
    if not s.grids:
        return _pilot(s, out)
    coarse, fine = sum(_shooters(s, f) for f in out), _shooters(s, 1)
    if coarse > SEARCH_COST * fine:
        return [], (f"not used (cost): the levels {out} have {coarse} shooting rows in all, more than "
                    f"{SEARCH_COST:g} x the reported patches' {fine}; the search could cost more than it saves")
    return out + [1], f"the search: levels {out} ({coarse} rows in all) before the reported patches ({fine})"


def _pilot(s, out) -> tuple:
    """level_factors without grid points: the receivers' patches are reported, so the levels are compared at
    a sample of them (exchange.py) and only the two coarsest run before the reported patches (a pilot, at
    most PILOT_COST x their rows): their Richardson estimate either keeps the finer of the two or, when it
    does not meet the budget, is extrapolated to the reported patches (a level between would cost as
    much as it saves: its patches' gather grows with its triangles)."""
    if not any(o.role == "receiver" for o in s.objs):
        return [], "not used: no grid points and no receivers (only fluxes are reported)"
    if len(out) < 2:
        return [], "not used: without grid points the pilot needs two coarser levels, a step in patch size apart"
    coarse, fine = sum(_shooters(s, f) for f in out[:2]), _shooters(s, 1)
    if coarse > PILOT_COST * fine:
        return [], (f"not used (cost): the pilot's levels {out[:2]} have {coarse} shooting rows, more than "
                    f"{PILOT_COST:g} x the reported patches' {fine}")
    return out[:2] + [1], (f"the pilot (no grid points): levels {out[:2]} ({coarse} rows in all), compared at "
                           f"up to {PROBE_PATCHES} of the receivers' patches, before the reported patches ({fine})")


def _shooters(s, factor) -> int:
    """Shooting patches at a level (make_patches' counts: cheap, no geometry kept)."""
    n = 0
    for k, o in enumerate(s.objs):
        if s.include[k] and s.rho_eff[k] > 0:
            h = o.patch_size_m * factor if o.patch_size_m is not None and o.role != "emitter" else o.patch_size_m
            n += len(make_patches(o.mesh, h))
    return n


def level_members(s, d, m, lv: Level):
    """(Members on the level's patches, {reflecting emitter: its direct flux per level patch}): the
    stage-1 patches replaced by the level's, each cluster's direct flux the sum of its fine
    patches'; the lamps that joined as absorbers as they were."""
    n, nc = s.n_pat, len(lv.pat.areas)
    pat = ExchangePatches(*(np.concatenate([getattr(lv.pat, f), getattr(m.pat, f)[n:]])
                            for f in ("centroids", "normals", "areas", "corners", "obj", "rho")))
    phi_d = np.concatenate([np.bincount(lv.cluster, weights=m.phi_d[:n], minlength=nc), m.phi_d[n:]])
    p_off = np.concatenate([lv.pat.centroids + s.d_off * lv.pat.normals, m.p_off[n:]])
    u0 = pat.rho * phi_d
    lm = replace(m, pat=pat, p_off=p_off, phi_d=phi_d, u0=u0, shooters=np.nonzero(pat.rho > 0)[0], n_ex=len(pat.areas))
    direct = {e: np.concatenate([np.bincount(lv.cluster, weights=d.per_emitter[s.objs[e].name][:n] * m.pat.areas[:n],
                                             minlength=nc), np.zeros(m.n_ex - n)])
              for e in s.emit_idx if s.include[e]}
    return lm, direct


def _fine_parents(o):
    return make_patches(o.mesh, o.patch_size_m).parent


def _locate(mesh, points, parents, coarse, h):
    """Index into `coarse` (make_patches(mesh, h)) of the patch holding each point, which lies on
    mesh triangle parents[i]: its barycentric (s, t) in the parent scaled by the parent's n gives the
    cell (i, j) and whether it is the cell's upper or lower triangle; the coarse patches' own
    centroids are keyed the same way."""
    corners = mesh.corners
    longest = np.sqrt(np.max([((corners[:, (k + 1) % 3] - corners[:, k]) ** 2).sum(-1) for k in range(3)], axis=0))
    n = np.maximum(1, np.ceil(longest / h - 1e-9)).astype(np.int64)

    def keys(p, par):
        v0, e1, e2 = corners[par, 0], corners[par, 1] - corners[par, 0], corners[par, 2] - corners[par, 0]
        d = p - v0
        d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
        b1, b2 = (d * e1).sum(1), (d * e2).sum(1)
        det = d11 * d22 - d12 * d12
        S, T = (d22 * b1 - d12 * b2) / det * n[par], (d11 * b2 - d12 * b1) / det * n[par]
        i = np.clip(np.floor(S), 0, n[par] - 1).astype(np.int64)
        j = np.clip(np.floor(T), 0, n[par] - 1).astype(np.int64)
        up = ((S - i) + (T - j) < 1.0) | (i + j >= n[par] - 1)
        return ((par * (n.max() + 1) + i) * (n.max() + 1) + j) * 2 + up
    kc = keys(coarse.centroids, coarse.parent)
    order = np.argsort(kc)
    kf = keys(points, parents)
    pos = np.clip(np.searchsorted(kc[order], kf), 0, len(kc) - 1)
    found = kc[order][pos] == kf
    idx = order[pos]
    if not found.all():  # a point on a cell's diagonal (rounding): the nearest coarse centroid of its parent
        for q in np.nonzero(~found)[0]:
            same = np.nonzero(coarse.parent == parents[q])[0]
            idx[q] = same[np.argmin(((coarse.centroids[same] - points[q]) ** 2).sum(1))]
    return idx


def reconstruct(lv: Level, fine_pat, flux_c: np.ndarray, n_fine: int) -> np.ndarray:
    """(n_fine,) flux per fine patch from the flux each coarse patch received (flux_c, (n_coarse,)):
    irradiance E_c = flux_c / (its fine patches' area), plus the least-squares in-plane gradient
    to its neighbours (same object, same plane, centroids within NEIGHBOURS_REACH x its size),
    evaluated at the fine centroids, clamped to the range of E over the cluster and its
    neighbours, then scaled so that the cluster's fine patches sum to flux_c exactly."""
    cl = lv.cluster
    nc = len(lv.pat.areas)
    a_f = fine_pat.areas[:n_fine]
    a_c = np.bincount(cl, weights=a_f, minlength=nc)
    e_c = np.where(a_c > 0, flux_c / np.where(a_c > 0, a_c, 1.0), 0.0)
    x_c = np.column_stack([np.bincount(cl, weights=a_f * fine_pat.centroids[:n_fine, j], minlength=nc)
                           for j in range(3)]) / np.where(a_c > 0, a_c, 1.0)[:, None]
    grad, lo, hi = _gradients(lv, x_c, e_c, a_c > 0)
    e_f = e_c[cl] + np.einsum("ij,ij->i", grad[cl], fine_pat.centroids[:n_fine] - x_c[cl])
    e_f = np.clip(e_f, lo[cl], hi[cl])
    flux_f = e_f * a_f
    got = np.bincount(cl, weights=flux_f, minlength=nc)
    scale = np.where(got > 0, flux_c / np.where(got > 0, got, 1.0), 0.0)
    even = (got <= 0) & (flux_c > 0)  # all clamped to 0: the cluster's flux spread by area
    out = flux_f * scale[cl]
    out[even[cl]] = (flux_c / np.where(a_c > 0, a_c, 1.0))[cl][even[cl]] * a_f[even[cl]]
    return out


def _gradients(lv: Level, x_c, e_c, ok):
    """Per coarse patch: the in-plane gradient of E (weighted least squares, weights 1 / d^2, over its
    neighbours) and the range [lo, hi] of E over it and its neighbours."""
    p = lv.pat
    nc = len(p.areas)
    grad = np.zeros((nc, 3))
    lo, hi = e_c.copy(), e_c.copy()
    plane = np.round(np.column_stack([p.normals, np.einsum("ij,ij->i", p.normals, p.centroids)]), 6)
    key = np.concatenate([p.obj[:, None].astype(float), plane], 1)
    _, grp = np.unique(key, axis=0, return_inverse=True)
    grp = np.asarray(grp).ravel()
    for g in np.unique(grp):
        idx = np.nonzero((grp == g) & ok)[0]
        if len(idx) < 3:
            continue
        for a0 in range(0, len(idx), CHUNK):
            _fit(idx, idx[a0:a0 + CHUNK], x_c, e_c, lv.size_m, p.normals, grad, lo, hi)
    return grad, lo, hi


def _fit(idx, rows, x_c, e_c, size_m, normals, grad, lo, hi):
    """_gradients for the patches `rows` against the candidates idx (one plane)."""
    d = x_c[idx][None, :, :] - x_c[rows][:, None, :]  # (r, m, 3)
    r2 = (d ** 2).sum(-1)
    near = (r2 > 0) & (r2 <= ((NEIGHBOURS_REACH * size_m[rows]) ** 2)[:, None])
    w = np.where(near, 1.0 / np.where(r2 > 0, r2, 1.0), 0.0)
    de = e_c[idx][None, :] - e_c[rows][:, None]
    m = np.einsum("ab,abi,abj->aij", w, d, d)
    rhs = np.einsum("ab,abi,ab->ai", w, d, de)
    tr = np.trace(m, axis1=1, axis2=2) + 1e-30
    n = normals[rows]
    m += n[:, :, None] * n[:, None, :] * tr[:, None, None] + np.eye(3)[None] * 1e-9 * tr[:, None, None]
    grad[rows] = np.linalg.solve(m, rhs[:, :, None])[:, :, 0]
    big = np.where(near, de, 0.0)
    lo[rows] = e_c[rows] + np.minimum(big.min(1), 0.0)
    hi[rows] = e_c[rows] + np.maximum(big.max(1), 0.0)
