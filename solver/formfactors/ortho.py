"""Parallel (orthographic) z-buffered views of an emitter: its visible projected area per direction.

The far-field intensity of a Lambertian surface toward a direction d is I(d) = sum_f L_f A_f
max(0, n_f . d) V_f(d) (Lambert's cosine law; Ashdown 1993): the projected area of what an observer infinitely
far away along d sees, weighted by radiance. An orthographic camera looking along -d computes it
with the z-buffer of raster.py: the parallel projection gives the cosine, the depth test the
self-shadowing and the occluders, and every pixel weighs the same area (pixel side^2).

raster.py is a pinhole rasteriser (it divides u and v by the depth w and takes 1/w as the depth
key). It is used unchanged: each vertex is handed over as (u k, v k, k) with k = 1 / depth_key,
so the divide gives back (u, v) and the interpolated 1/k is depth_key, an affine function of the
position, exact in screen space for a parallel projection. depth_key = 2 R + p . d lies in
[R, 3 R] for a point within the bounding sphere (radius R, centre at the origin) and grows toward
the observer, as raster.py's "nearest = largest 1/w" needs.
"""
from __future__ import annotations

import numpy as np

from ..core.constants import ORTHO_PAIR_BUDGET
from .raster import Views, rasterize
from .views import tangent_frames


def ortho_views(directions: np.ndarray, vertices: np.ndarray, n_emit_vertices: int, radius: float,
                n: int, depth_radius: float | None = None, index0: int | None = None):
    """One parallel view per unit direction d (D, 3), looking along -d, of vertices (V, 3) centred
    on the emitter's bounding sphere (radius). Square pixels of side 2 radius / n; the window is
    the bounding box of the emitter's projection (the first n_emit_vertices vertices), so an
    elongated lamp seen end-on gets fewer pixels, never smaller ones.

    index0: the index of the first view in the whole set (the grid offset sequence).
    depth_radius (default radius) bounds |vertex| of every vertex, occluders included.
    Returns the views, the vertices in the pre-divided form raster.py expects (see above) and the
    pixel area (m2)."""
    rd = radius if depth_radius is None else max(radius, depth_radius)
    w = -directions
    u, v = tangent_frames(w)
    # the image is turned by atan(1 / golden ratio) = 31.7 degrees about the view axis, the slope
    # farthest from every rational slope, and each view's grid is shifted by its own fraction of a
    # pixel (the R2 sequence, Roberts 2018). With the grid tied to the world axes and to the
    # silhouette's bounding box, the straight edges of an axis-aligned lamp fall along pixel rows
    # and every view makes the same whole-row counting error (measured on a capped 4 x 6 cm
    # cylinder at n = 64: +-1.5 % of I_max, alternating from one gamma to the next; max 0.74 % once
    # turned; a turn varying per view (golden angle) left outliers of 1.5 %). On a sphere at n = 32
    # the aligned grid biased the flux by +1.2 %, the shifted one by < 0.01 %.
    i = np.arange(len(directions)) + (0 if index0 is None else index0)
    a = np.arctan(2.0 / (1.0 + np.sqrt(5.0)))
    ca, sa = np.cos(a), np.sin(a)
    u, v = ca * u + sa * v, ca * v - sa * u
    basis = np.stack([u, v, w], 1)  # (D, 3, 3)
    q = np.matmul(vertices[None, :, :], basis.transpose(0, 2, 1))  # (D, V, 3): u, v, depth along w
    k = 1.0 / (2.0 * rd - q[..., 2])  # depth key 2R - p.w = 2R + p.d in [R, 3R]
    qe = q[:, :n_emit_vertices]
    px = 2.0 * radius / n
    d = len(directions)
    jx, jy = (i * 0.7548776662466927 + 0.5) % 1.0, (i * 0.5698402909980532 + 0.5) % 1.0
    x0 = (np.floor(qe[..., 0].min(1) / px - jx) + jx) * px
    y0 = (np.floor(qe[..., 1].min(1) / px - jy) + jy) * px
    nx = np.maximum(1, np.ceil((qe[..., 0].max(1) - x0) / px)).astype(np.int64)
    ny = np.maximum(1, np.ceil((qe[..., 1].max(1) - y0) / px)).astype(np.int64)
    views = Views(origin=np.zeros((d, 3)), basis=basis, x0=x0, y0=y0, dx=np.full(d, px),
                  dy=np.full(d, px), nx=nx, ny=ny)
    qv = np.stack([q[..., 0] * k, q[..., 1] * k, k], -1)
    return views, qv, px * px


def visible_radiance_area(directions: np.ndarray, vertices: np.ndarray, tri_idx: np.ndarray,
                          n_emit_vertices: int, n_emit: int, emit_normals: np.ndarray,
                          radiance: np.ndarray, radius: float, n: int, cull_back: bool,
                          progress=None, depth_radius: float | None = None) -> np.ndarray:
    """sum over emitter triangles of radiance x visible projected area (m2), per direction (D,).

    vertices (emitter first, then occluders) centred on the emitter's bounding sphere; tri_idx
    (T_all, 3), the first n_emit the emitter's; emit_normals (n_emit, 3) unit; radiance (n_emit,)
    L per emitter triangle. A triangle emits toward d only from its front side (n . d > 0); every
    triangle, emitting or not, hides what lies behind it. cull_back: the emitter is closed, so its
    back faces are hidden behind its front faces and need not be drawn. progress(done, total) is
    called after each batch of directions."""
    t_all = len(tri_idx)
    is_emit = np.arange(t_all) < n_emit
    out = np.zeros(len(directions))
    facing_all = directions @ emit_normals.T > 0  # (D, n_emit)
    per_view = max(1, int(facing_all.sum(1).mean()) + (t_all - n_emit))
    batch = max(1, ORTHO_PAIR_BUDGET // per_view)
    for s in range(0, len(directions), batch):
        dirs = directions[s:s + batch]
        facing = facing_all[s:s + batch]
        views, qv, pixel_area = ortho_views(dirs, vertices, n_emit_vertices, radius, n, depth_radius, s)
        mask = np.ones((len(dirs), t_all), dtype=bool)
        if cull_back:
            mask[:, :n_emit] = facing
        pair_view, pair_tri = np.nonzero(mask)
        stats = rasterize(views, qv, tri_idx, pair_view, pair_tri,
                          lambda v, ix, iy: np.full(len(v), pixel_area), 0.0)
        emits = is_emit[pair_tri]
        emits[emits] = facing[pair_view[emits], pair_tri[emits]]
        wts = stats.win_weight[emits] * radiance[pair_tri[emits]]
        out[s:s + len(dirs)] = np.bincount(pair_view[emits], weights=wts, minlength=len(dirs))
        if progress is not None:
            progress(min(s + batch, len(directions)), len(directions))
    return out
