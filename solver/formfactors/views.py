"""Form factors by projection: hemicube, focused plane, the paper's pixel ratio, and the hybrid.

All four rasterise the emitter (and occluders) with a z-buffer (raster.py), so the lamp's own
triangles hide each other: that is the self-shadowing. They differ in where the pixels are and
how a pixel is weighted:

- hemicube: five faces around the receiver normal (Cohen & Greenberg 1985). Each pixel weighs its
  exact delta form factor, the integral of cos / (pi r^2) over the pixel: on the top face a
  difference of four corner-rectangle factors (Modest #10), on a side face a difference of four
  perpendicular-rectangle factors (Modest #11). The faces then sum to 1 exactly, instead of the
  1 + 0.542 / N^2 of Cohen & Greenberg's weights at the pixel centres (the midpoint rule's
  quadrature error).
- focused: one image plane perpendicular to the direction of the lamp's bounding sphere, its window
  the bounding box of the lamp's projection, so a small far lamp fills the image. Its pixel grid is
  turned by atan(1 / golden ratio) about the view axis (FOCUSED_TURN; as ortho.py's views): tied to
  the world axes, a lamp's straight edges (a stick's legs) fell along pixel rows and every edge
  pixel erred alike (lying 3U stick, focused 48 on the desk: 1.26 % RMS aligned, 0.24 % turned). A pixel at plane
  coordinates (x, y) subtends dA / (1 + x^2 + y^2)^(3/2) (Sillion & Puech 1989); times the cosine
  at the receiver, (x a_u + y a_v + a_w) / sqrt(1 + x^2 + y^2) with a the receiver normal in view
  coordinates, over pi. Receivers near or inside the bounding sphere fall back to the hemicube.
- paper: the seed paper's literal rule, covered hemicube pixels divided by all 3 N^2 pixels.
- hybrid: each triangle's exact analytic form factor times the fraction of its delta form factor
  that survives the depth test (Baum, Rushmeier & Winget 1989's hybrid): exact where a triangle is
  wholly visible or wholly hidden, pixel error only along the lamp's own shadow edges.
"""
from __future__ import annotations

import numpy as np

from .analytic import point_triangle_form_factors
from .raster import Views, rasterize


CULL = True  # skip triangles facing away (closed lamps) or below the horizon; False only to measure it


def _corner_ff(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Signed form factor from the origin (normal +z) to the rectangle [0,x] x [0,y] at height 1
    (Modest #10, extended as an odd function of x and y)."""
    a, b = np.abs(x), np.abs(y)
    sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
    f = (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)
    return np.sign(x) * np.sign(y) * f


def _side_ff(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Signed form factor from the origin (normal +z) to the rectangle x' in [0,x], z' in [0,z] in
    the plane y = 1 (Modest #11 with c = 1, b = |x|, a = z; odd in x)."""
    b = np.abs(x)
    safe = np.where(b > 0, b, 1.0)
    X, Y = z / safe, 1.0 / safe
    s = np.sqrt(X * X + Y * Y)
    f = (np.arctan(1.0 / Y) - Y / s * np.arctan(1.0 / s)) / (2 * np.pi)
    return np.where((b > 0) & (z > 0), np.sign(x) * f, 0.0)


_TABLES: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def hemicube_tables(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact delta form factors: top face (n, n) indexed [iy, ix], one side face (n/2, n)
    indexed [height, ix]. Their total (top + 4 sides) is 1 to rounding."""
    if n not in _TABLES:
        _TABLES.clear()  # keep one resolution: at n = 4096 the tables are 0.2 GB
        e = np.linspace(-1.0, 1.0, n + 1)
        g = _corner_ff(e[None, :], e[:, None])
        top = g[1:, 1:] - g[1:, :-1] - g[:-1, 1:] + g[:-1, :-1]
        h = np.linspace(0.0, 1.0, n // 2 + 1)
        p = _side_ff(e[None, :], h[:, None])
        side = p[1:, 1:] - p[1:, :-1] - p[:-1, 1:] + p[:-1, :-1]
        _TABLES[n] = (top, side)
    return _TABLES[n]


_FLAT: dict[int, np.ndarray] = {}


def hemicube_flat(n: int) -> np.ndarray:
    """The top and side tables one after the other, flat (cached: at n = 4096 it is 200 MB)."""
    if n not in _FLAT:
        top, side = hemicube_tables(n)
        _FLAT.clear()
        _FLAT[n] = np.concatenate([top.ravel(), side.ravel()])
    return _FLAT[n]


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents t1, t2 per normal with t1 x t2 = n (Frisvad 2012's branch-free frame is
    not needed here: pick the world axis least aligned with n)."""
    ax = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    t1 = np.cross(normals, ax)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(normals, t1)


BAND_PIXELS = 1 << 20  # a hemicube face larger than this is rasterised in bands of rows


def hemicube_views(points: np.ndarray, normals: np.ndarray, n: int):
    """Views of the five faces per receiver: top, then sides +t1, -t1, +t2, -t2; a face of more
    than BAND_PIXELS pixels is cut into bands of rows, each its own view (its own z-buffer), so
    memory stays bounded up to n = 4096. Returns the views, per view 0 (top) or 1 (side), per view
    its first row in the face, and the number of views per receiver."""
    r = len(points)
    t1, t2 = tangent_frames(normals)
    faces = [np.stack([t1, t2, normals], 1), np.stack([t2, normals, t1], 1), np.stack([t2, normals, -t1], 1),
             np.stack([t1, normals, t2], 1), np.stack([t1, normals, -t2], 1)]
    rows = max(1, BAND_PIXELS // n)
    basis, kind, row0, nrows = [], [], [], []
    for f, b in enumerate(faces):
        face_rows = n if f == 0 else n // 2
        for start in range(0, face_rows, rows):
            basis.append(b)
            kind.append(0 if f == 0 else 1)
            row0.append(start)
            nrows.append(min(rows, face_rows - start))
    per = len(kind)
    kind, row0, nrows = (np.tile(np.array(x, dtype=np.int64), r) for x in (kind, row0, nrows))
    views = Views(origin=np.repeat(points, per, axis=0),
                  basis=np.stack(basis, 1).reshape(per * r, 3, 3),  # receiver-major order
                  x0=np.full(per * r, -1.0),
                  y0=np.where(kind == 0, -1.0, 0.0) + row0 * (2.0 / n),
                  dx=np.full(per * r, 2.0 / n), dy=np.full(per * r, 2.0 / n),
                  nx=np.full(per * r, n, dtype=np.int64), ny=nrows)
    return views, kind, row0, per


def view_vertices(views: Views, vertices: np.ndarray) -> np.ndarray:
    """(B, V, 3) every vertex in the (u, v, w) coordinates of every view."""
    d = vertices[None, :, :] - views.origin[:, None, :]
    return np.matmul(d, views.basis.transpose(0, 2, 1))


FOCUSED_TURN = True  # False only to measure it (tests/test_raster.py)
_TURN = np.arctan(2.0 / (1.0 + np.sqrt(5.0)))
_TURN_COS, _TURN_SIN = np.cos(_TURN), np.sin(_TURN)


def focused_views(points: np.ndarray, normals: np.ndarray, centre: np.ndarray,
                  vertices: np.ndarray, n_emit_vertices: int, n: int):
    """One view per receiver aimed at the lamp, window = bounding box of the lamp's projection,
    square pixels, n pixels along the longer side. Returns the views, every vertex in view
    coordinates, and the receiver normals in view coordinates (for the pixel weights)."""
    w = centre[None, :] - points
    w /= np.linalg.norm(w, axis=1)[:, None]
    u, v = tangent_frames(w)
    if FOCUSED_TURN:
        u, v = _TURN_COS * u + _TURN_SIN * v, _TURN_COS * v - _TURN_SIN * u
    basis = np.stack([u, v, w], 1)  # (R, 3, 3)
    views = Views(points.copy(), basis, *np.zeros((4, len(points))),
                  np.zeros(len(points), np.int64), np.zeros(len(points), np.int64))
    qv = view_vertices(views, vertices)
    qe = qv[:, :n_emit_vertices]
    x, y = qe[..., 0] / qe[..., 2], qe[..., 1] / qe[..., 2]
    xmin, xmax, ymin, ymax = x.min(1), x.max(1), y.min(1), y.max(1)
    span = np.maximum(xmax - xmin, ymax - ymin)
    pad = 1e-9 * span
    xmin, ymin = xmin - pad, ymin - pad
    d = (span + 2 * pad) / n
    views.x0, views.y0, views.dx, views.dy = xmin, ymin, d, d
    views.nx = np.maximum(1, np.ceil((xmax + pad - xmin) / d)).astype(np.int64)
    views.ny = np.maximum(1, np.ceil((ymax + pad - ymin) / d)).astype(np.int64)
    a = np.einsum("rij,rj->ri", basis, normals)
    return views, qv, a


def focused_bands(views: Views, qv: np.ndarray, a: np.ndarray, n: int):
    """Focused views of more than BAND_PIXELS pixels cut into bands of rows, each its own view (its
    own z-buffer), as hemicube_views cuts its faces: the lamp fills a focused view, so at n = 4096
    one view's candidate pixels took 4.6 GB (five desk points peaked at 11.3 GB with the pilot,
    issue 23); in bands of 2^20 pixels memory stays bounded. Every view gets the same number of
    bands (the last ones may be empty), receiver-major. Returns (views, qv, a, bands per
    receiver); up to n = 1024 (the focused ladder) nothing is cut."""
    rows = max(1, BAND_PIXELS // n)
    per = -(-n // rows)
    if per == 1:
        return views, qv, a, 1
    start = np.tile(np.arange(per, dtype=np.int64) * rows, len(views))
    rep = lambda x: np.repeat(x, per, axis=0)  # noqa: E731
    banded = Views(origin=rep(views.origin), basis=rep(views.basis), x0=rep(views.x0),
                   y0=rep(views.y0) + start * rep(views.dy), dx=rep(views.dx), dy=rep(views.dy),
                   nx=rep(views.nx), ny=np.clip(rep(views.ny) - start, 0, rows))
    return banded, rep(qv), rep(a), per


def _active_pairs(points, normals, ctx):
    """Per receiver, the triangles that matter: emitting triangles facing the receiver, and (for an
    open emitter) its back-facing triangles and all occluder triangles as blockers; each only if
    some corner is above the receiver's horizon. Returns (mask (R, T_all), front (R, T_emit))."""
    te = ctx.n_emit
    pn = np.einsum("ri,ri->r", points, normals)
    inside_sphere = len(ctx.all_tri_idx) == te + ctx.n_lids  # the lids lie on the emitter's holes
    if inside_sphere and (normals @ ctx.centre - pn >= ctx.radius).all():
        above = np.ones((len(points), len(ctx.all_tri_idx)), dtype=bool)  # the whole bounding sphere is above
    else:
        hv = (ctx.all_vertices @ normals.T - pn[None, :]) > 0  # (V, R)
        t = ctx.all_tri_idx
        above = (hv[t[:, 0]] | hv[t[:, 1]] | hv[t[:, 2]]).T  # (R, T_all)
    front = points @ ctx.emit_normals.T - ctx.emit_offset[None, :] > 0
    mask = above
    if ctx.closed:
        mask[:, :te] &= front
        if ctx.n_lids:  # the lids are oriented outward with the emitter (mesh.cap_holes): cull them alike
            lid = ctx.all_planes[te:te + ctx.n_lids]
            mask[:, te:te + ctx.n_lids] &= points @ lid[:, :3].T - lid[:, 3][None, :] > 0
    if not CULL:  # measurement switch (bench/): rasterise everything, same answer, more work
        mask = np.ones_like(mask)
    return mask, front & above[:, :te]


def distance_bound(points: np.ndarray, ctx, first: int = 0, active=None, on_plane: float = 0.0) -> np.ndarray:
    """Lower bound of the distance from each receiver to the nearest triangle, over the triangles
    from index `first` on (where `active` (R, T - first) is True, and, with on_plane > 0, whose
    plane is farther than on_plane x the triangle's reach (centre distance + radius) from the
    receiver; none: inf). The bound per triangle is the larger of its plane's distance and the
    distance to its bounding sphere."""
    pl, sp = ctx.all_planes[first:], ctx.all_spheres[first:]
    plane = np.abs(points @ pl[:, :3].T - pl[:, 3][None, :])
    centre = np.sqrt(((points[:, None, :] - sp[None, :, :3]) ** 2).sum(-1))
    lower = np.maximum(plane, centre - sp[None, :, 3])
    if active is not None:
        lower = np.where(active, lower, np.inf)
    if on_plane > 0:
        lower = np.where(plane > on_plane * (centre + sp[None, :, 3]), lower, np.inf)
    return lower.min(axis=1) if lower.shape[1] else np.full(len(points), np.inf)


def hemicube_near(points: np.ndarray, ctx) -> np.ndarray:
    """Near-plane distance per receiver: 1e-6 lamp radii, or half a lower bound of the distance to
    the nearest triangle when the receiver is closer than that, so that a
    receiver almost touching the lamp does not clip away the surface in front of it (down to 1e-30
    radii: closer is "on the surface", where every method gives the edge-on answer). Half the bound
    also keeps every pixel's ray: a point with w < d / 2 at distance d is more than 60 degrees off
    the face's axis, outside the face (whose corners are at 54.7 degrees)."""
    return np.clip(0.5 * distance_bound(points, ctx), 1e-30 * ctx.radius, ctx.near)


ON_PLANE = 1e-10  # focused view: a receiver this close (relative) to an occluder's plane is on it


def focused_near(points: np.ndarray, ctx, mask: np.ndarray) -> np.ndarray:
    """Near-plane distance per focused view: half the distance to the lamp's bounding sphere (the
    lamp is all beyond it), and, with occluders, at most half the lower bound of the distance to
    the nearest active occluder triangle (issue 13: a plate near the receiver was clipped away).
    A point with w < d / 2 at distance d is more than 60 degrees off the view axis, outside the
    lamp's cone (at most 30 degrees half-angle beyond FOCUS_MIN_DISTANCE radii), so what the plane
    drops cannot hide the lamp. Without occluders nothing is computed (the lamp-only speed).
    A receiver within ON_PLANE of an occluder triangle's reach from its plane counts as on that
    plane (edge-on: it does not pull the near plane in): closer, a plane through the receiver up to
    rounding would be clipped at w ~ 1e-16 and its projection would be noise (a floor point at the
    foot of an occluding wall lost half its light); at ON_PLANE the projected directions are still
    good to 1e-16 / ON_PLANE = 1e-6 rad."""
    dist = np.linalg.norm(points - ctx.centre, axis=1)
    near = np.maximum(ctx.near, 0.5 * (dist - ctx.radius))
    te = ctx.n_emit
    if len(ctx.all_tri_idx) > te:
        occ = 0.5 * distance_bound(points, ctx, te, mask[:, te:], ON_PLANE)
        near = np.minimum(near, np.maximum(occ, 1e-30 * ctx.radius))
    return near


PROBE_BUDGET = 2_000_000  # (probe, occluder triangle) ray tests at once


def _probe_unblocked(points, normals, ctx, tri):
    """1.0 where no occluder triangle cuts the segment from each receiver to a point of its emitter
    triangle above the receiver's horizon, else 0.0 (hybrid, for a triangle that covers no pixel
    centre and whose centroid is below the horizon, so in no hemicube face: its visibility would
    otherwise default to 1 whatever hides it). The point: halfway between the horizon and the
    highest corner on the segment from the centroid to that corner (inside the triangle). Ray test:
    Moller & Trumbore 1997, hits with 1e-9 < t < 1 - 1e-9."""
    c = ctx.emit_corners[tri] - points[:, None, :]  # (K, 3, 3) relative to the receiver
    h = np.einsum("kij,kj->ki", c, normals)
    top = np.take_along_axis(c, np.argmax(h, 1)[:, None, None], 1)[:, 0]
    g, hg, ht = c.mean(1), h.mean(1), h.max(1)
    s = 0.5 * (1.0 + np.clip(-hg / np.where(ht > hg, ht - hg, 1.0), 0.0, 1.0))
    q = g + s[:, None] * (top - g)  # the probe, relative to the receiver
    oc = ctx.all_vertices[ctx.all_tri_idx[ctx.n_emit:]]  # (T_o, 3, 3)
    out = np.ones(len(tri))
    step = max(1, PROBE_BUDGET // len(oc))
    for k0 in range(0, len(tri), step):
        k = slice(k0, k0 + step)
        o = oc[None] - points[k, None, None, :]  # (k, T_o, 3, 3)
        e1, e2, sv = o[:, :, 1] - o[:, :, 0], o[:, :, 2] - o[:, :, 0], -o[:, :, 0]
        d = q[k, None, :]
        pv = np.cross(d, e2)
        det = (e1 * pv).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u = (sv * pv).sum(-1) * inv
            qv = np.cross(sv, e1)
            v = (d * qv).sum(-1) * inv
            t = (e2 * qv).sum(-1) * inv
        hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < 1 - 1e-9)
        out[k] = np.where(hit.any(1), 0.0, 1.0)
    return out


SINGLE_MAX_RESOLUTION = 512  # float32 rasterisation up to this focused resolution (raster.py)


def _single(view, method, n, ctx) -> bool:
    """float32 for the focused view of a closed lamp alone (or closed by its lids): every vertex is
    then beyond the near plane, pixel coordinates are at most SINGLE_MAX_RESOLUTION (float32 rounds
    an edge function there by < 0.03 pixel^2), and with back faces culled no two rasterised
    triangles overlap near a shared edge, where float32's depths (6e-8 relative) could pick the
    wrong one: overlaps are between different parts of the lamp, far apart in depth. Open lamps
    (back faces as blockers), occluders (near the receiver, possibly coplanar) and hemicubes keep
    float64."""
    return (view == "focused" and method != "hybrid" and n <= SINGLE_MAX_RESOLUTION and ctx.closed
            and CULL and len(ctx.all_tri_idx) == ctx.n_emit + ctx.n_lids)


def projected_form_factors(points: np.ndarray, normals: np.ndarray, ctx, method: str, n: int,
                           view: str) -> np.ndarray:
    """Form factors (R, T_emit) by rasterisation; view 'hemicube' or 'focused'."""
    r = len(points)
    te = ctx.n_emit
    mask, front = _active_pairs(points, normals, ctx)
    if view == "hemicube":
        views, kind, row0, per = hemicube_views(points, normals, n)
        qv = view_vertices(views, ctx.all_vertices)
        flat = hemicube_flat(n)
        base = np.where(kind == 0, 0, n * n) + row0 * n

        if method == "paper":
            def weight_fn(v, ix, iy):
                return np.full(len(v), 1.0 / (3.0 * n * n))
        else:
            def weight_fn(v, ix, iy):
                return flat[base[v] + iy * n + ix]
        near = np.repeat(hemicube_near(points, ctx), per)
    else:
        views, qv, a = focused_views(points, normals, ctx.centre, ctx.all_vertices,
                                     ctx.n_emit_vertices, n)
        views, qv, a, per = focused_bands(views, qv, a, n)

        def weight_fn(v, ix, iy):
            x = views.x0[v] + (ix + 0.5) * views.dx[v]
            y = views.y0[v] + (iy + 0.5) * views.dy[v]
            cos_num = x * a[v, 0] + y * a[v, 1] + a[v, 2]
            return np.maximum(cos_num, 0.0) * (views.dx[v] * views.dy[v] / np.pi) / (1 + x * x + y * y) ** 2

        near = focused_near(points, ctx, mask)
        if per > 1:
            near = np.repeat(near, per)
    vmask = np.repeat(mask, per, axis=0) if per > 1 else mask  # (B, T_all)
    pair_view, pair_tri = np.nonzero(vmask)
    stats = rasterize(views, qv, ctx.all_tri_idx, pair_view, pair_tri, weight_fn, near,
                      hybrid=(method == "hybrid"), single=_single(view, method, n, ctx))
    emit = pair_tri < te
    key = (pair_view[emit] // per) * te + pair_tri[emit]
    win = np.bincount(key, weights=stats.win_weight[emit], minlength=r * te).reshape(r, te)
    if method != "hybrid":
        # a closed emitter's back faces were never rasterised (the mask culls them), so only an
        # open one's blockers need zeroing (np.where on a random mask is slow)
        return win if ctx.closed and CULL else np.where(front, win, 0.0)
    inw = np.bincount(key, weights=stats.in_weight[emit], minlength=r * te).reshape(r, te)
    inn = np.bincount(key, weights=stats.in_count[emit], minlength=r * te).reshape(r, te)
    winn = np.bincount(key, weights=stats.win_count[emit], minlength=r * te).reshape(r, te)
    cen = np.full(r * te, -1, dtype=np.int8)
    np.maximum.at(cen, key, stats.centroid_visible[emit])
    cen = cen.reshape(r, te)
    with np.errstate(invalid="ignore", divide="ignore"):
        vis = np.where(inw > 0, win / np.where(inw > 0, inw, 1.0),
                       np.where(inn > 0, winn / np.where(inn > 0, inn, 1.0),
                                np.where(cen >= 0, cen, 1).astype(np.float64)))
    lost = front & (inn == 0) & (cen < 0)  # no pixel centre, centroid in no view: below the horizon
    if len(ctx.all_tri_idx) > te and lost.any():
        ri, ti = np.nonzero(lost)
        vis[ri, ti] = _probe_unblocked(points[ri], normals[ri], ctx, ti)
    fa = point_triangle_form_factors(points, normals, ctx.emit_corners, ctx.emit_normals)
    return np.where(front, fa * vis, 0.0)
