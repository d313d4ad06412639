"""Z-buffer rasterisation of triangles into many small pinhole views at once.

A view is a pinhole camera at a receiver: origin o, orthonormal rows (u, v, w) and an image window
on the plane w = 1, x in [x0, x0 + nx dx], y in [y0, y0 + ny dy], pixel centres at half-integers.
A hemicube is five views (Cohen & Greenberg 1985), the focused view is one (Sillion & Puech 1989
single plane, aimed at the lamp). Every (view, triangle) pair that can show up is rasterised in one
vectorised pass: candidate pixels are the pair's bounding box, an inside test on barycentric
coordinates, and 1/w interpolated linearly in screen space (exact for planar triangles) is the
depth; the nearest candidate per pixel wins (the z-buffer). Nothing loops over triangles or pixels.

Returned per pair: the summed pixel weight of the pixels it wins (its delta form factor sum),
and, for the analytic-weighted hybrid, the summed weight of the pixels it covers before the depth
test, the count of those pixels, and whether its centroid is visible (for triangles too small to
cover a pixel centre).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CANDIDATE_BUDGET = 2_000_000  # candidate pixels expanded at once (about 150 MB of temporaries)
# pixels one z-buffer spans (its views' pixels, 16 bytes each with the owners: 64 MB): without it a
# chunk of views with few candidates each (a 2 cm cube in 256 hemicubes of 2048) spanned 3.2e9
# pixels (a 24 GB allocation, a MemoryError)
ZBUF_BUDGET = 1 << 22


@dataclass
class Views:
    origin: np.ndarray  # (B, 3)
    basis: np.ndarray  # (B, 3, 3) rows u, v, w
    x0: np.ndarray  # (B,)
    y0: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    nx: np.ndarray  # (B,) int64
    ny: np.ndarray

    def __len__(self) -> int:
        return len(self.x0)


@dataclass
class PairStats:
    win_weight: np.ndarray  # (P,) summed weight of won pixels
    in_weight: np.ndarray  # (P,) summed weight of covered pixels before the depth test
    in_count: np.ndarray  # (P,) number of covered pixels before the depth test
    win_count: np.ndarray  # (P,) number of won pixels
    centroid_visible: np.ndarray  # (P,) int8: 1 visible, 0 hidden, -1 centroid not in this view


def clip_near(q: np.ndarray, eps) -> tuple[np.ndarray, np.ndarray]:
    """Clip triangles given in view coordinates (P, 3, 3) to w >= eps (scalar or (P,) array)
    (Sutherland & Hodgman 1974).

    Returns the clipped triangles (P', 3, 3) and the index of the source triangle of each. A
    triangle with one corner inside becomes one triangle, with two corners inside two; the winding
    is kept.
    """
    eps = np.broadcast_to(np.asarray(eps, dtype=np.float64), (len(q),))
    inside = q[..., 2] >= eps[:, None]
    k = inside.sum(1)
    out, src = [q[k == 3]], [np.nonzero(k == 3)[0]]
    for kind in (1, 2):
        sel = np.nonzero(k == kind)[0]
        if len(sel) == 0:
            continue
        ins = inside[sel]
        # roll corners so that the odd one out (the lone inside corner, or the lone outside one) is first
        first = np.argmax(ins if kind == 1 else ~ins, axis=1)
        idx = (first[:, None] + np.arange(3)[None, :]) % 3
        t = np.take_along_axis(q[sel], idx[:, :, None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        e = eps[sel]

        def cut(p0, p1):
            s = (e - p0[:, 2]) / (p1[:, 2] - p0[:, 2])
            r = p0 + s[:, None] * (p1 - p0)
            r[:, 2] = e
            return r

        if kind == 1:  # a inside: triangle (a, a-b cut, c-a cut)
            out.append(np.stack([a, cut(a, b), cut(c, a)], 1))
            src.append(sel)
        else:  # a outside, b and c inside: quad (b, c, c-a cut, a-b cut)
            ab, ca = cut(a, b), cut(c, a)
            out.append(np.stack([b, c, ca], 1))
            out.append(np.stack([b, ca, ab], 1))
            src.extend([sel, sel])
    return np.concatenate(out), np.concatenate(src)


def _project_pairs(views, qv, tri_idx, pair_view, pair_tri, near_v, single=False):
    """Screen coordinates of the pairs' corners: X, Y (pixel units) and I = 1/w, each (3, P'),
    and src (P',): the pair of each row. Pairs wholly beyond the near plane are projected from
    each view's vertices (projected once per view, then gathered); pairs crossing it are clipped
    in 3-D first (hemicube faces, occluders behind the receiver) and may give two rows. single:
    float32 when no pair needs clipping (float64 otherwise)."""
    nv = qv.shape[1]
    # (3, P) flat vertex ids (np.take: fancy indexing along axis 1 is 5 times slower)
    vid = np.take(np.ascontiguousarray(tri_idx.T), pair_tri, axis=1) + pair_view * nv
    w = qv[..., 2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        iw = 1.0 / w
        px = ((qv[..., 0] * iw - views.x0[:, None]) * (1.0 / views.dx)[:, None]).ravel()
        py = ((qv[..., 1] * iw - views.y0[:, None]) * (1.0 / views.dy)[:, None]).ravel()
    iw = iw.ravel()
    if (w >= near_v[:, None]).all():  # every vertex beyond every view's near plane (focused views)
        if single:
            px, py, iw = px.astype(np.float32), py.astype(np.float32), iw.astype(np.float32)
        return px[vid], py[vid], iw[vid], np.arange(len(pair_view))
    wp = w.ravel()[vid]
    near_p = near_v[pair_view]
    front = np.minimum(np.minimum(wp[0], wp[1]), wp[2]) >= near_p
    src = np.nonzero(front)[0]
    fv = np.take(vid, src, axis=1)
    X, Y, I = px[fv], py[fv], iw[fv]
    part = np.nonzero(~front & (np.maximum(np.maximum(wp[0], wp[1]), wp[2]) >= near_p))[0]
    if len(part):
        q = qv.reshape(-1, 3)[np.take(vid, part, axis=1).T]  # (Pp, 3, 3)
        qc, sp = clip_near(q, near_p[part])
        pvc = pair_view[part[sp]]
        iwc = 1.0 / qc[..., 2]
        pxc = (qc[..., 0] * iwc - views.x0[pvc][:, None]) * (1.0 / views.dx[pvc])[:, None]
        pyc = (qc[..., 1] * iwc - views.y0[pvc][:, None]) * (1.0 / views.dy[pvc])[:, None]
        X, Y, I = (np.concatenate([a, b.T], 1) for a, b in ((X, pxc), (Y, pyc), (I, iwc)))
        src = np.concatenate([src, part[sp]])
    return X, Y, I, src


# Box classes: boxes of up to 3 x 3 pixels by their exact shape (every candidate is in the box),
# then boxes up to 4, 6 and 8 pixels a side on a square grid (candidates outside the box masked);
# all tested on a fixed grid of candidates by broadcasting (no per-pixel gathers). Larger boxes
# are expanded pixel by pixel.
SHAPES = [(w, h) for h in (1, 2, 3) for w in (1, 2, 3)] + [(4, 4), (6, 6), (8, 8)]
LARGE = len(SHAPES)  # the class of larger boxes, expanded pixel by pixel
DEAD = LARGE + 1  # rows whose box holds no pixel centre, or degenerate ones
_GRIDS = [tuple(g.ravel()[:, None] for g in np.meshgrid(np.arange(w), np.arange(h))) for w, h in SHAPES]
_GRIDS_F = {dt: [(gx.astype(dt), gy.astype(dt)) for gx, gy in _GRIDS] for dt in (np.float32, np.float64)}
# a triangle whose doubled area is below this fraction of |e1 x e2|'s two terms is degenerate
DEGENERATE = {np.float64: 1e-12, np.float32: 1e-6}


def _box_class(bw, bh):
    """The class of each box (SHAPES index, LARGE, or DEAD for an empty box)."""
    side = np.maximum(bw, bh)
    square = np.searchsorted(np.array([3, 4, 6, 8]), side) + 8  # 9, 10, 11 for sides 4, 6, 8; 12 larger
    cls = np.where(side <= 3, (bh - 1) * 3 + (bw - 1), square)
    cls[bw * bh == 0] = DEAD
    return cls


def _boxes(views, X, Y, pv):
    """Per row: the pixel bounding box (ix0, iy0, width, height; pixel centres at half-integers),
    clipped to the view, and the signed doubled area (pixel units); degenerate rows get width 0."""
    nxv, nyv = views.nx[pv], views.ny[pv]
    with np.errstate(invalid="ignore"):  # (an axis-0 reduction of (3, P) is 5 times slower)
        ix0 = np.maximum(np.ceil(np.minimum(np.minimum(X[0], X[1]), X[2]) - 0.5), 0).astype(np.int64)
        ix1 = np.minimum(np.floor(np.maximum(np.maximum(X[0], X[1]), X[2]) - 0.5), nxv - 1).astype(np.int64)
        iy0 = np.maximum(np.ceil(np.minimum(np.minimum(Y[0], Y[1]), Y[2]) - 0.5), 0).astype(np.int64)
        iy1 = np.minimum(np.floor(np.maximum(np.maximum(Y[0], Y[1]), Y[2]) - 0.5), nyv - 1).astype(np.int64)
    e1x, e1y, e2x, e2y = X[1] - X[0], Y[1] - Y[0], X[2] - X[0], Y[2] - Y[0]
    p1, p2 = e1x * e2y, e2x * e1y
    area2 = p1 - p2
    ok = (np.abs(area2) > DEGENERATE[X.dtype.type] * (np.abs(p1) + np.abs(p2)) + np.finfo(X.dtype).tiny) \
        & np.isfinite(area2)
    bw = np.maximum(ix1 - ix0 + 1, 0) * ok
    bh = np.maximum(iy1 - iy0 + 1, 0) * ok
    return ix0, iy0, bw, bh, area2


def _edges(X, Y, I, area2):
    """Edge functions of each row's triangle, stacked (3, L) per coefficient.

    Watertight (the rule of hardware rasterisers): E_k(x, y) = A x + B y + C over the edge from
    corner k+1 to corner k+2 with A = ya - yb, B = xb - xa and C = -(A px + B py), p the edge's
    lexicographically smaller endpoint (float64), or C = -(A (xa + xb) + B (ya + yb)) / 2 (float32,
    no np.where). Swapping the endpoints negates A, B and C exactly in floating point (a - b =
    -(b - a), sums and products commute), so the two triangles that share an edge evaluate
    bit-identical values of opposite sign at every pixel centre and none falls through the crack.
    The anchored form also gives E = 0 exactly at a centre on an axis-aligned edge through p, so
    two collinear edges of different lengths from p (a triangle clipped at the near plane beside
    an unclipped one) share those centres out by the rule below; the float32 form (only for a
    closed lamp's unclipped focused view) lost a hemicube column there, C = xa yb - xb ya more. F_k = s E_k (s = sign of the area) is
    positive inside. A centre exactly on an edge (F_k = 0) belongs to the triangle whose inward
    edge normal s (A, B) points to +x, or to +y when A = 0 (the top-left rule): exactly one of the
    two. Barycentrics b_k = F_k / |2 area|; depth 1/w = sum_k F_k q_k with q_k = (1/w_k) / |2 area|."""
    s = np.copysign(1.0, area2)
    with np.errstate(divide="ignore"):
        inv = 1.0 / np.abs(area2)
    a, b = (1, 2, 0), (2, 0, 1)
    A = (Y[a, :] - Y[b, :]) * s
    B = (X[b, :] - X[a, :]) * s
    if X.dtype == np.float32:
        C = (A * (X[a, :] + X[b, :]) + B * (Y[a, :] + Y[b, :])) * -0.5
    else:  # anchored at the lexicographically smaller endpoint (2 np.where per edge)
        xa, ya, xb, yb = X[a, :], Y[a, :], X[b, :], Y[b, :]
        swap = (xa > xb) | ((xa == xb) & (ya > yb))
        C = -(A * np.where(swap, xb, xa) + B * np.where(swap, yb, ya))
    own = (A > 0) | ((A == 0) & (B > 0))
    bits = np.int32 if X.dtype == np.float32 else np.int64
    T = (~own).astype(bits).view(X.dtype)  # 0 or the least subnormal (its bits; F >= T > 0: F > 0)
    return A, B, C, T, I * inv


def _candidates(lo, hi, cls, ix0, iy0, bw, bh, A, B, C, T, Q):
    """Covered pixel centres of rows lo..hi (sorted by class): (row, ix, iy, depth)."""
    out = []
    dt = A.dtype.type
    bounds = np.searchsorted(cls[lo:hi], np.arange(LARGE + 1)) + lo
    ixh, iyh = (ix0[lo:hi] + 0.5).astype(dt), (iy0[lo:hi] + 0.5).astype(dt)  # pixel centres, exact
    for c_id, (gw, gh) in enumerate(SHAPES):
        a, b = bounds[c_id], bounds[c_id + 1]
        if a == b:
            continue
        ox, oy = _GRIDS[c_id]
        fx, fy = _GRIDS_F[dt][c_id]
        xc = ixh[a - lo:b - lo] + fx  # (candidates, rows): exact, integers and halves
        yc = iyh[a - lo:b - lo] + fy
        f = [A[k, a:b] * xc + B[k, a:b] * yc + C[k, a:b] for k in range(3)]
        m = (f[0] >= T[0, a:b]) & (f[1] >= T[1, a:b]) & (f[2] >= T[2, a:b])
        if c_id >= 9:  # square grids: candidates outside the box
            m &= (ox < bw[a:b]) & (oy < bh[a:b])
        idx = np.flatnonzero(m)
        k, j = np.divmod(idx, b - a)
        fl = [fk.ravel()[idx] for fk in f]
        jj = j + a
        out.append((jj, ix0[jj] + ox[k, 0], iy0[jj] + oy[k, 0],
                    fl[0] * Q[0][jj] + fl[1] * Q[1][jj] + fl[2] * Q[2][jj]))
    a = bounds[LARGE]
    if a < hi:  # larger boxes: every pixel centre of the box
        c = bw[a:hi] * bh[a:hi]
        row = np.repeat(np.arange(a, hi), c)
        local = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
        iy_l, ix_l = np.divmod(local, bw[row])
        ix, iy = ix0[row] + ix_l, iy0[row] + iy_l
        xc, yc = (ix + 0.5).astype(dt), (iy + 0.5).astype(dt)
        f = [A[k][row] * xc + B[k][row] * yc + C[k][row] for k in range(3)]
        inside = (f[0] >= T[0][row]) & (f[1] >= T[1][row]) & (f[2] >= T[2][row])
        depth = f[0] * Q[0][row] + f[1] * Q[1][row] + f[2] * Q[2][row]
        out.append((row[inside], ix[inside], iy[inside], depth[inside]))
    if not out:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e, np.zeros(0, A.dtype)
    return tuple(np.concatenate(z) for z in zip(*out)) if len(out) > 1 else out[0]


def _row_order(views: Views, pv, counts, cls):
    """Views in groups whose candidates fit CANDIDATE_BUDGET and whose pixels fit ZBUF_BUDGET (a
    view is never split: each z-buffer sees all of its view's triangles); rows sorted by group, then
    by box class, dead rows dropped. Which group a view falls in changes no value (every pair
    belongs to one view). Returns (order of the live rows, their number, each view's first pixel,
    each view's group)."""
    pix_per_view = views.nx * views.ny
    view_off = np.concatenate([[0], np.cumsum(pix_per_view)])
    view_cum = np.cumsum(np.bincount(pv, weights=counts, minlength=len(views)))
    group_of_view = (np.concatenate([[0], view_cum[:-1]]) // CANDIDATE_BUDGET
                     + view_off[:-1] // ZBUF_BUDGET).astype(np.int64)
    ngroups = int(group_of_view[-1]) + 1
    key = cls if ngroups == 1 else group_of_view[pv] * (DEAD + 1) + cls
    order = np.argsort(key.astype(np.int16) if key.size == 0 or key.max() < 32767 else key, kind="stable")
    nlive = int(np.count_nonzero(cls < DEAD))
    order = order[:nlive] if ngroups == 1 else order[np.nonzero(cls[order] < DEAD)[0]]
    return order, nlive, view_off, group_of_view


def _depth_test(views: Views, pv, j, ix, iy, depth, view_off, lo, hi):
    """One group's z-buffer: (view of each candidate, won, the pixel's nearest depth, the buffer,
    its first pixel's index). The nearest candidate per pixel wins; exact depth ties that survive
    the fill rule (coincident triangles) get one owner per pixel."""
    v = pv[j]
    base = int(view_off[pv[lo:hi].min()])
    lp = view_off[v] - base + iy * views.nx[v] + ix
    zbuf = np.full(int(lp.max()) + 1, -np.inf, dtype=depth.dtype)
    np.maximum.at(zbuf, lp, depth)
    zc = zbuf[lp]
    win = depth >= zc
    cand = np.nonzero(win)[0]
    owner = np.full(len(zbuf), -1, dtype=np.int64)
    owner[lp[cand]] = cand
    win[cand] = owner[lp[cand]] == cand
    return v, win, zc, zbuf, base


def rasterize(views: Views, qv: np.ndarray, tri_idx: np.ndarray, pair_view: np.ndarray,
              pair_tri: np.ndarray, weight_fn, near, hybrid: bool = False, single: bool = False) -> PairStats:
    """Rasterise the pairs (view pair_view[i], triangle pair_tri[i]) with one z-buffer per view.
    pair_view must be sorted (np.nonzero of a (views, triangles) mask gives that).

    qv: (B, V, 3) every vertex in the coordinates (u, v, w) of every view; tri_idx: (T, 3) vertex
    indices. weight_fn(view_index, ix, iy) gives each candidate pixel's weight (its delta form
    factor). near: scalar or (B,) near-plane distance. With hybrid, pairs that cover no pixel
    centre get a centroid visibility test against the z-buffer. single (not with hybrid): screen
    coordinates, edge functions and depths in float32 when no pair crosses the near plane, for
    well-conditioned views only (pixel coordinates of a few hundred, depths of one lamp: the
    focused view); still watertight (the edge functions' exact antisymmetry holds in any
    precision), the pixel centres' inside tests move by < 1e-3 pixel.
    """
    npairs = len(pair_view)
    win_w = np.zeros(npairs)
    in_w = np.zeros(npairs)
    in_n = np.zeros(npairs, dtype=np.int64)
    win_n = np.zeros(npairs, dtype=np.int64)
    cen_vis = np.full(npairs, -1, dtype=np.int8)
    if npairs == 0:
        return PairStats(win_w, in_w, in_n, win_n, cen_vis)
    near_v = np.broadcast_to(np.asarray(near, dtype=np.float64), (len(views),))
    X, Y, I, src = _project_pairs(views, qv, tri_idx, pair_view, pair_tri, near_v, single and not hybrid)
    pv = pair_view[src]
    ix0, iy0, bw, bh, area2 = _boxes(views, X, Y, pv)
    cls = _box_class(bw, bh)
    order, nlive, view_off, group_of_view = _row_order(views, pv, bw * bh, cls)
    if nlive == 0:
        if hybrid:
            _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near_v, None, in_n, None, 0,
                           view_off, cen_vis)
        return PairStats(win_w, in_w, in_n, win_n, cen_vis)
    (X, Y, I), area2 = (np.take(a, order, axis=1) for a in (X, Y, I)), area2[order]
    src, pv, ix0, iy0, bw, bh, cls = (a[order] for a in (src, pv, ix0, iy0, bw, bh, cls))
    A, B, C, T, Q = _edges(X, Y, I, area2)
    gb = np.concatenate([[0], np.nonzero(np.diff(group_of_view[pv]))[0] + 1, [nlive]])
    for lo, hi in zip(gb[:-1], gb[1:]):
        j, ix, iy, depth = _candidates(lo, hi, cls, ix0, iy0, bw, bh, A, B, C, T, Q)
        if len(j) == 0:
            continue
        v, win, zc, zbuf, base = _depth_test(views, pv, j, ix, iy, depth, view_off, lo, hi)
        src_pair = src[j]
        if not hybrid:
            win_w += np.bincount(src_pair[win], weights=weight_fn(v[win], ix[win], iy[win]),
                                 minlength=npairs)
            continue
        wts = weight_fn(v, ix, iy)
        win_w += np.bincount(src_pair[win], weights=wts[win], minlength=npairs)
        win_n += np.bincount(src_pair[win], minlength=npairs)
        # covered = won or clearly hidden; a candidate that lost only a depth tie (the same
        # surface) is neither, so a wholly visible triangle counts 1
        counted = win | (depth < zc * (1.0 - 1e-9))
        in_w += np.bincount(src_pair[counted], weights=wts[counted], minlength=npairs)
        in_n += np.bincount(src_pair[counted], minlength=npairs)
        # pair_view is sorted, so the group's pairs (covering or not) are one index range
        vlo, vhi = int(pv[lo:hi].min()), int(pv[lo:hi].max())
        p0, p1 = np.searchsorted(pair_view, [vlo, vhi + 1])
        _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near_v, np.arange(p0, p1), in_n,
                       zbuf, base, view_off, cen_vis)
    if hybrid:
        # pairs in views without any candidate: no z-buffer there, the centroid is visible if in view
        _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near_v, None, in_n, None, 0,
                       view_off, cen_vis)
    return PairStats(win_w, in_w, in_n, win_n, cen_vis)


def fragments(views: Views, qv: np.ndarray, tri_idx: np.ndarray, pair_view: np.ndarray,
              pair_tri: np.ndarray, near=0.0):
    """Every covered pixel centre of every pair, before any depth test (an A-buffer's fragments,
    Carpenter 1984): (pair index, view, ix, iy, depth 1/w) per fragment, in groups of views as
    rasterize forms them (arguments as rasterize's). The fill rule is rasterize's: a pixel centre
    on an edge shared by two triangles belongs to exactly one of them, so a line through a closed
    mesh crosses it an even number of times (formfactors/lines.py)."""
    e = np.zeros(0, dtype=np.int64)
    if len(pair_view) == 0:
        return e, e, e, e, np.zeros(0)
    near_v = np.broadcast_to(np.asarray(near, dtype=np.float64), (len(views),))
    X, Y, I, src = _project_pairs(views, qv, tri_idx, pair_view, pair_tri, near_v)
    pv = pair_view[src]
    ix0, iy0, bw, bh, area2 = _boxes(views, X, Y, pv)
    cls = _box_class(bw, bh)
    order, nlive, _, group_of_view = _row_order(views, pv, bw * bh, cls)
    if nlive == 0:
        return e, e, e, e, np.zeros(0)
    (X, Y, I), area2 = (np.take(a, order, axis=1) for a in (X, Y, I)), area2[order]
    src, pv, ix0, iy0, bw, bh, cls = (a[order] for a in (src, pv, ix0, iy0, bw, bh, cls))
    A, B, C, T, Q = _edges(X, Y, I, area2)
    gb = np.concatenate([[0], np.nonzero(np.diff(group_of_view[pv]))[0] + 1, [nlive]])
    out = []
    for lo, hi in zip(gb[:-1], gb[1:]):
        j, ix, iy, depth = _candidates(lo, hi, cls, ix0, iy0, bw, bh, A, B, C, T, Q)
        out.append((src[j], pv[j], ix, iy, depth))
    return tuple(np.concatenate(z) for z in zip(*out))


def _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near, group_pairs, in_n, zbuf, base,
                   view_off, cen_vis):
    """Visibility of the centroid of pairs that covered no pixel centre, against the z-buffer."""
    if group_pairs is None:
        cand = np.nonzero((in_n == 0) & (cen_vis < 0))[0]
    else:
        cand = group_pairs[in_n[group_pairs] == 0]
    if len(cand) == 0:
        return
    v = pair_view[cand]
    qk = qv[v[:, None], tri_idx[pair_tri[cand]]]  # (C, 3, 3)
    qc = qk.mean(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (qc[:, 0] / qc[:, 2] - views.x0[v]) / views.dx[v]
        y = (qc[:, 1] / qc[:, 2] - views.y0[v]) / views.dy[v]
    inview = (qc[:, 2] >= near[v]) & (x >= 0) & (x < views.nx[v]) & (y >= 0) & (y < views.ny[v])
    cand, v, x, y, qc, qk = cand[inview], v[inview], x[inview], y[inview], qc[inview], qk[inview]
    if len(cand) == 0:
        return
    if zbuf is None:
        cen_vis[cand] = 1
        return
    gpix = view_off[v] + np.floor(y).astype(np.int64) * views.nx[v] + np.floor(x).astype(np.int64)
    lp = gpix - base
    okz = (lp >= 0) & (lp < len(zbuf))
    zb = np.where(okz, zbuf[np.clip(lp, 0, len(zbuf) - 1)], -np.inf)
    # visible unless something covers that pixel clearly nearer: by more than the triangle's own
    # depth range, so that a neighbour on the same smooth surface does not count as an occluder
    iwk = 1.0 / np.maximum(qk[..., 2], near[v][:, None])
    tol = iwk.max(1) - iwk.min(1) + 1e-9 / qc[:, 2]
    cen_vis[cand] = (1.0 / qc[:, 2] + tol >= zb).astype(np.int8)
