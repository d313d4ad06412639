"""The exchange rows of an emitter that reflects: its own light from the lamp side's lines.

An emitter that reflects (tube reflectance, a lamp in a reflector) is thousands of small patches
that mostly see each other. Its rows are not item buffers at each patch (3.9 ms each on the
8,224-triangle spiral: minutes per lamp) but the lamp side's global lines (lamp_side.py), which
already give every patch's split, summing to 1:
- to its own patches, front side (self_src -> self_dst): received there, re-reflected;
- to its own back side, other objects' back sides, and the fronts of objects without exchange
  patches: absorbed (`absorb`, per object);
- to nothing: escaped (`sky`);
- to the front of another object with exchange patches (`spread`, per object): received on that
  object's patches, spread over them as the item buffer of the patch's cluster spreads it
  (clusters: cells of its patches' centroids and normal directions, at most LAMP_CLUSTERS, one
  hemicube row at the patch nearest each cluster's centroid; an object that row misses gets the
  lamp's direct light's spread over it, or its patch areas'). The lines fix how much of a patch's
  light reaches each object; the cluster only fixes where on it.
So shooting through these rows splits every shot exactly (shoot_lamp), and two identical lamps
with identical surroundings have identical rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.mesh import bounding_sphere, make_patches
from ...formfactors.itembuffer import object_rows, targets_context
from .patches import OFFSET_REL

LAMP_CLUSTERS = 64  # at most this many cluster rows per reflecting lamp
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)


@dataclass(frozen=True)
class LampShooter:
    patches: np.ndarray  # (P,) exchange index of each of the lamp's patches
    self_src: np.ndarray  # (K,) index into patches
    self_dst: np.ndarray  # (K,) exchange index struck
    self_frac: np.ndarray  # (K,)
    spread: np.ndarray  # (P, n_obj) to each other object's exchange patches (front)
    absorb: np.ndarray  # (P, n_obj) absorbed without reflection
    sky: np.ndarray  # (P,)
    cluster: np.ndarray  # (P,) cluster of each patch
    weights: np.ndarray  # (C, n_ex): each object's block of a cluster's row sums to 1 (or 0: no spread there)
    decisions: dict


def clusters(centroids, normals, areas, radius, most=LAMP_CLUSTERS):
    """(cluster per patch, representative patch per cluster): cells of side radius / k (the finest k
    of 1, 2, 3, 4, 6, 8 with at most `most` cells) by the axis nearest each normal, so that the two
    sides of a thin part never share a cluster; the representative is the member nearest its
    cluster's area-weighted centroid."""
    lo = centroids.min(0)
    grp = np.zeros(len(centroids), dtype=np.int64)
    for k in (1, 2, 3, 4, 6, 8):
        key = np.column_stack([np.floor((centroids - lo) / (radius / k)).astype(np.int64), np.argmax(normals @ AXES.T, 1)])
        g = np.asarray(np.unique(key, axis=0, return_inverse=True)[1]).ravel()
        if g.max() + 1 > most and k > 1:
            break
        grp = g
    n = int(grp.max()) + 1
    a = np.bincount(grp, weights=areas, minlength=n)
    cen = np.column_stack([np.bincount(grp, weights=areas * centroids[:, j], minlength=n) for j in range(3)]) / a[:, None]
    d2 = ((centroids - cen[grp]) ** 2).sum(1)
    order = np.lexsort((d2, grp))
    return grp, order[np.searchsorted(grp[order], np.arange(n))]


def lamp_shooter(s, m, e, L, n: int, direct) -> LampShooter:
    """The LampShooter of emitter e (in the exchange, reflectance > 0) from its LampFractions L;
    n: the exchange's hemicube resolution for the cluster rows; direct: (n_ex,) the lamp's direct
    flux per exchange patch (the spread where a cluster row misses an object)."""
    pat, n_obj = m.pat, len(s.objs)
    own = np.nonzero(pat.obj == e)[0]
    has = np.zeros(n_obj, dtype=bool)
    has[np.unique(pat.obj)] = True
    spread_to = has.copy()
    spread_to[e] = False
    spread = np.where(spread_to[None, :], L.rows_front, 0.0)
    absorb = L.rows_back + np.where(~has[None, :], L.rows_front, 0.0)
    absorb[:, e] = L.rows_back[:, e]
    weights = np.zeros((0, m.n_ex))
    cl = np.zeros(len(own), dtype=np.int64)
    dec = {"rows": "global lines (the lamp side's), every patch"}
    if spread.any():
        lp = make_patches(s.objs[e].mesh, s.objs[e].patch_size_m)
        _, rad = bounding_sphere(s.objs[e].mesh.vertices)
        cl, rep = clusters(lp.centroids, lp.normals, lp.areas, rad)
        pts = lp.centroids[rep] + OFFSET_REL * rad * lp.normals[rep]
        tg = targets_context(pat.corners)
        f, _ = object_rows(pts, lp.normals[rep], tg, s.closed_obj[pat.obj], pat.obj, n_obj, n, False)
        weights = _normalised(f, pat, direct, e)
        dec["spread"] = (f"over the other objects' patches by {len(rep)} cluster rows (hemicube {n}); how much "
                         f"reaches each object: the lines")
    return LampShooter(patches=own, self_src=L.self_src, self_dst=own[L.self_dst], self_frac=L.self_frac,
                       spread=spread, absorb=absorb, sky=L.sky, cluster=cl, weights=weights, decisions=dec)


def _normalised(f, pat, direct, e):
    """Each object's block of each cluster row f (C, n_ex) scaled to sum to 1; a block the row
    misses takes the lamp's direct flux on that object's patches, or their areas."""
    obj = pat.obj
    w = f.copy()
    w[:, obj == e] = 0.0
    for k in range(int(obj.max()) + 1):
        sel = obj == k
        if k == e or not sel.any():
            continue
        tot = w[:, sel].sum(1)
        fall = direct[sel] if direct[sel].sum() > 0 else pat.areas[sel]
        w[np.ix_(tot <= 0, sel)] = fall / fall.sum()
        w[np.ix_(tot > 0, sel)] /= tot[tot > 0][:, None]
    return w


def shoot_lamp(ls: LampShooter, u: np.ndarray, obj: np.ndarray, n_obj: int):
    """One shot of the lamp's unshot flux (u: over every exchange patch): (received (n_ex,),
    absorbed per object (n_obj,), escaped). received + absorbed + escaped = u over the lamp."""
    ul = u[ls.patches]
    # float even when the lamp never sees itself (bincount of no weights is int64)
    r = np.bincount(ls.self_dst, weights=ls.self_frac * ul[ls.self_src], minlength=len(u)).astype(np.float64)
    if len(ls.weights):
        per = np.zeros((len(ls.weights), n_obj))
        np.add.at(per, ls.cluster, ul[:, None] * ls.spread)
        r += (per[:, obj] * ls.weights).sum(0)
    return r, ul @ ls.absorb, float(ul @ ls.sky)
