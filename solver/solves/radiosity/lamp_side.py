"""Stage 3, lamp side of the balance: where each emitter's light goes first, from every patch.

Per emitter, from every one of its patches (no sampling), the fractions of its light that strike
itself (front or back, and on which of its own patches), each other object (front or back side)
and nothing (escaped directly):
- global lines (formfactors/lines.py: LINE_DIRECTIONS parallel views of LINE_PIXELS pixels across
  the lamp, every depth layer) over the lamp's patches and every other object's triangles; each
  patch's split sums to 1, so the bookkeeping closes to rounding, and the lines depend on the
  geometry only (identical lamps in identical surroundings absorb identical flux);
- exact point-to-triangle factors at every patch centroid when nothing can block (a convex lamp
  and no occluder: it cannot see itself).
An emitter that reflects takes its own direct light from these lines (membership.py) instead of
from the direct stage, and shoots its reflections through them (lamp_rows.py). Yields
("lamp balance", done, total).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.constants import LINE_DIRECTIONS, LINE_PIXELS
from ...core.mesh import bounding_sphere, make_patches
from ...formfactors.analytic import point_triangle_form_factors
from ...formfactors.lines import line_jobs, lines_job, merge_lines
from .patches import OFFSET_REL

ANALYTIC_PAIRS = 2_000_000  # (patch, triangle) pairs per chunk of the analytic lamp side
# lines of at most this many (direction, triangle) pairs run in this process unless the pool already
# runs: the bundled spiral's 1.05 M take about 1.2 s CPU, about what starting two spawn workers costs
INLINE_PAIRS = 2_000_000


@dataclass(frozen=True)
class LampFractions:
    front: np.ndarray  # (n_obj,) area-weighted fraction of the lamp's light to each front side
    back: np.ndarray  # (n_obj,) ... to each back side
    areas: np.ndarray  # (P,) the lamp's patches
    rows_front: np.ndarray  # (P, n_obj) per patch, summing with rows_back and sky to 1
    rows_back: np.ndarray
    sky: np.ndarray  # (P,) escaped directly
    self_src: np.ndarray  # (K,) front hits on its own patches: source patch,
    self_dst: np.ndarray  # (K,) ... struck patch,
    self_frac: np.ndarray  # (K,) ... fraction of the source's light (they sum to rows_front[:, e])
    method: str
    without_lines: int  # patches no line left (split as the lamp's mean)


@dataclass(frozen=True)
class LampSide:
    lamps: dict  # emitter index -> LampFractions
    decisions: dict  # emitter name -> its "lamp_side" decision


def lamp_side_stage(s, d, workers, runner):
    """Stage 3 (module docstring); d: the direct stage's Direct (its occluders per emitter). Yields
    progress, returns LampSide."""
    objs = s.objs
    lamps, dec = {}, {}
    for e in s.emit_idx:
        o = objs[e]
        de = d.decisions[o.name]
        if not de["occluders"] and bool(de.get("emitter_convex")):
            lamps[e] = _analytic_lamp(s, e)
        else:
            lamps[e] = yield from _lines_lamp(s, e, workers, runner)
        L = lamps[e]
        dec[o.name] = {
            "patches": int(len(L.areas)), "form_factors": L.method,
            "self_fraction": float(L.front[e] + L.back[e]),
            "escaped_fraction": float(1.0 - L.front.sum() - L.back.sum())}
        if L.without_lines:
            dec[o.name]["patches_without_lines"] = L.without_lines
    return LampSide(lamps=lamps, decisions=dec)


def _lines_lamp(s, e, workers, runner):
    """One emitter's fractions by global lines over every object (module docstring)."""
    objs = s.objs
    lp = make_patches(objs[e].mesh, objs[e].patch_size_m)
    others = [k for k in range(len(objs)) if k != e]
    corners = np.concatenate([lp.corners] + [objs[k].mesh.corners for k in others])
    obj_of = np.concatenate([np.full(len(lp), e)] + [np.full(len(objs[k].mesh.triangles), k) for k in others])
    jobs = line_jobs(corners, len(lp), LINE_DIRECTIONS, LINE_PIXELS, workers)
    counts, done = [None] * len(jobs), 0
    small = LINE_DIRECTIONS * len(corners) <= INLINE_PAIRS
    for i, c in runner.run(lines_job, jobs, inline=small):
        counts[i] = c
        done += len(jobs[i].directions)
        yield "lamp balance", done, LINE_DIRECTIONS
    lt = merge_lines(counts, len(lp), corners, LINE_DIRECTIONS, LINE_PIXELS)
    return _fractions(lt, lp.areas, obj_of, e, len(objs))


def _fractions(lt, areas, obj_of, e, n_obj) -> LampFractions:
    """LampFractions of merged lines; a patch without lines (smaller than about 2 / LINE_DIRECTIONS
    pixel) gets the lamp's mean split: its row is the sum of all lines, normalised."""
    src, dst, back, cnt = lt.src, lt.dst, lt.back, lt.count
    empty = np.nonzero(lt.total == 0)[0]
    total = lt.total
    if len(empty):
        k, inv = np.unique(np.column_stack([dst, back]), axis=0, return_inverse=True)
        mean = np.bincount(np.asarray(inv).ravel(), weights=cnt, minlength=len(k))
        src = np.concatenate([src, np.repeat(empty, len(k))])
        dst = np.concatenate([dst, np.tile(k[:, 0], len(empty))])
        back = np.concatenate([back, np.tile(k[:, 1].astype(bool), len(empty))])
        cnt = np.concatenate([cnt, np.tile(mean, len(empty))])
        total = total.copy()
        total[empty] = mean.sum()
    frac = cnt / total[src]
    p = len(areas)
    hit = dst >= 0
    obj = np.where(hit, obj_of[np.maximum(dst, 0)], -1)
    rows_front = np.zeros((p, n_obj))
    rows_back = np.zeros((p, n_obj))
    f, b = hit & ~back, hit & back
    np.add.at(rows_front, (src[f], obj[f]), frac[f])
    np.add.at(rows_back, (src[b], obj[b]), frac[b])
    sky = np.bincount(src[~hit], weights=frac[~hit], minlength=p)
    mine = f & (dst < p)
    a = areas / areas.sum()
    return LampFractions(front=a @ rows_front, back=a @ rows_back, areas=areas, rows_front=rows_front,
                         rows_back=rows_back, sky=sky, self_src=src[mine], self_dst=dst[mine], self_frac=frac[mine],
                         method=f"global lines: {LINE_DIRECTIONS} directions x {LINE_PIXELS} pixels, every patch",
                         without_lines=int(len(empty)))


def _analytic_lamp(s, e) -> LampFractions:
    """A convex lamp that nothing can block: exact point-to-triangle factors from every patch
    centroid to every other object's triangles (it cannot see itself)."""
    objs = s.objs
    lp = make_patches(objs[e].mesh, objs[e].patch_size_m)
    _, lrad = bounding_sphere(objs[e].mesh.vertices)
    pts = lp.centroids + OFFSET_REL * lrad * lp.normals
    corners = np.concatenate([o.mesh.corners for o in objs])
    obj = np.concatenate([np.full(len(o.mesh.triangles), k) for k, o in enumerate(objs)])
    front = np.zeros((len(lp), len(objs)))
    step = max(1, ANALYTIC_PAIRS // max(len(corners), 1))
    for a in range(0, len(lp), step):
        f = point_triangle_form_factors(pts[a:a + step], lp.normals[a:a + step], corners)
        for k in range(len(objs)):
            if k != e:
                front[a:a + step, k] = f[:, obj == k].sum(1)
    sky = 1.0 - front.sum(1)
    w = lp.areas / lp.areas.sum()
    z = np.zeros(0, dtype=np.int64)
    return LampFractions(front=w @ front, back=np.zeros(len(objs)), areas=lp.areas, rows_front=front,
                         rows_back=np.zeros_like(front), sky=sky, self_src=z, self_dst=z, self_frac=np.zeros(0),
                         method="analytic: a convex lamp and nothing that can block", without_lines=0)
