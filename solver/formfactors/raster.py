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


def rasterize(views: Views, qv: np.ndarray, tri_idx: np.ndarray, pair_view: np.ndarray,
              pair_tri: np.ndarray, weight_fn, near, hybrid: bool = False) -> PairStats:
    """Rasterise the pairs (view pair_view[i], triangle pair_tri[i]) with one z-buffer per view.
    pair_view must be sorted (np.nonzero of a (views, triangles) mask gives that).

    qv: (B, V, 3) every vertex in the coordinates (u, v, w) of every view; tri_idx: (T, 3) vertex
    indices. weight_fn(view_index, ix, iy) gives each candidate pixel's weight (its delta form
    factor). near: scalar or (B,) near-plane distance. With hybrid, pairs that cover no pixel
    centre get a centroid visibility test against the z-buffer.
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
    nv = qv.shape[1]
    # flat vertex ids of the three corners, one contiguous array per corner
    base_id = pair_view * nv
    ti = tri_idx[pair_tri]
    v0, v1, v2 = base_id + ti[:, 0], base_id + ti[:, 1], base_id + ti[:, 2]
    near_p = near_v[pair_view]
    wflat = qv[..., 2].ravel()
    w0, w1, w2 = wflat[v0], wflat[v1], wflat[v2]
    front = np.minimum(np.minimum(w0, w1), w2) >= near_p
    # pairs wholly beyond the near plane: project each vertex once per view, then gather
    with np.errstate(divide="ignore", invalid="ignore"):
        iwv = (1.0 / qv[..., 2]).ravel()
        pxv = ((qv[..., 0] * iwv.reshape(qv.shape[:2]) - views.x0[:, None]) * (1.0 / views.dx)[:, None]).ravel()
        pyv = ((qv[..., 1] * iwv.reshape(qv.shape[:2]) - views.y0[:, None]) * (1.0 / views.dy)[:, None]).ravel()
    if front.all():
        src = np.arange(npairs)
    else:
        src = np.nonzero(front)[0]
        v0, v1, v2 = v0[src], v1[src], v2[src]
    X0, X1, X2 = pxv[v0], pxv[v1], pxv[v2]
    Y0, Y1, Y2 = pyv[v0], pyv[v1], pyv[v2]
    I0, I1, I2 = iwv[v0], iwv[v1], iwv[v2]
    if len(src) < npairs:  # pairs crossing the near plane: clip in 3-D first (hemicube faces)
        part = np.nonzero(~front & (np.maximum(np.maximum(w0, w1), w2) >= near_p))[0]
        if len(part):
            q = qv.reshape(-1, 3)[np.stack([base_id[part] + ti[part, k] for k in range(3)], 1)]  # (Pp, 3, 3)
            qc, sp = clip_near(q, near_p[part])
            pvc = pair_view[part[sp]]
            iwc = 1.0 / qc[..., 2]
            pxc = (qc[..., 0] * iwc - views.x0[pvc][:, None]) * (1.0 / views.dx[pvc])[:, None]
            pyc = (qc[..., 1] * iwc - views.y0[pvc][:, None]) * (1.0 / views.dy[pvc])[:, None]
            X0, X1, X2 = (np.concatenate([a_, b_]) for a_, b_ in zip((X0, X1, X2), pxc.T))
            Y0, Y1, Y2 = (np.concatenate([a_, b_]) for a_, b_ in zip((Y0, Y1, Y2), pyc.T))
            I0, I1, I2 = (np.concatenate([a_, b_]) for a_, b_ in zip((I0, I1, I2), iwc.T))
            src = np.concatenate([src, part[sp]])
    pv = pair_view[src]
    nxv, nyv = views.nx[pv], views.ny[pv]
    with np.errstate(invalid="ignore"):
        ix0 = np.clip(np.ceil(np.minimum(np.minimum(X0, X1), X2) - 0.5), 0, nxv).astype(np.int64)
        ix1 = np.clip(np.floor(np.maximum(np.maximum(X0, X1), X2) - 0.5), -1, nxv - 1).astype(np.int64)
        iy0 = np.clip(np.ceil(np.minimum(np.minimum(Y0, Y1), Y2) - 0.5), 0, nyv).astype(np.int64)
        iy1 = np.clip(np.floor(np.maximum(np.maximum(Y0, Y1), Y2) - 0.5), -1, nyv - 1).astype(np.int64)
    bw = ix1 - ix0 + 1
    bh = iy1 - iy0 + 1
    # only triangles whose bounding box holds some pixel centre go on
    live = (bw > 0) & (bh > 0)
    if not live.all():
        live = np.nonzero(live)[0]
        X0, X1, X2, Y0, Y1, Y2 = X0[live], X1[live], X2[live], Y0[live], Y1[live], Y2[live]
        I0, I1, I2 = I0[live], I1[live], I2[live]
        src, pv, ix0, iy0, bw, bh = src[live], pv[live], ix0[live], iy0[live], bw[live], bh[live]
    # Watertight edge functions (the usual rule of hardware rasterisers): each edge's function
    # E(x, y) = A x + B y + C is computed from its two endpoints taken in a canonical order
    # (lexicographic on the projected coordinates), so the two triangles that share an edge evaluate
    # bit-identical values of opposite sign and no pixel centre falls through the crack between
    # them. F_k = m_k E_k is positive inside the triangle (m_k = +-1 folds the winding in); a pixel
    # centre exactly on an edge (F_k = 0) belongs to the triangle with m_k > 0: exactly one of the
    # two. Barycentrics b_k = F_k / |2 area|; depth 1/w = sum_k b_k / w_k.
    xs, ys = (X0, X1, X2), (Y0, Y1, Y2)
    area2 = (X1 - X0) * (Y2 - Y0) - (X2 - X0) * (Y1 - Y0)
    scale = np.abs((X1 - X0) * (Y2 - Y0)) + np.abs((X2 - X0) * (Y1 - Y0))
    ok = (np.abs(area2) > 1e-12 * scale + 1e-300) & np.isfinite(area2)
    counts = np.where(ok, bw * bh, 0)
    orient = np.where(area2 > 0, 1.0, -1.0)
    inv_abs = np.where(ok, 1.0 / np.where(ok, np.abs(area2), 1.0), 0.0)
    coef = []  # per edge k (opposite corner k): A_k, B_k, C_k, threshold_k, depth weight q_k
    for k in range(3):
        xa, ya, xb, yb = xs[(k + 1) % 3], ys[(k + 1) % 3], xs[(k + 2) % 3], ys[(k + 2) % 3]
        swap = (xa > xb) | ((xa == xb) & (ya > yb))
        ax_, ay_ = np.where(swap, xb, xa), np.where(swap, yb, ya)
        bx_, by_ = np.where(swap, xa, xb), np.where(swap, ya, yb)
        A, B = ay_ - by_, bx_ - ax_
        C = -(A * ax_ + B * ay_)
        m = np.where(swap, -orient, orient)
        coef += [m * A, m * B, m * C, np.where(m > 0, 0.0, 5e-324), (I0, I1, I2)[k] * inv_abs]
    EA0, EB0, EC0, T0, Q0, EA1, EB1, EC1, T1, Q1, EA2, EB2, EC2, T2, Q2 = coef
    # bounding-box classes: boxes up to 2x2, 3x3, ... 8x8 pixels are tested on a fixed grid of
    # candidates by broadcasting (no per-pixel gathers); larger boxes are expanded pixel by pixel
    box = np.maximum(bw, bh)
    sides = (2, 3, 4, 6, 8)
    size_class = np.searchsorted(np.array(sides), box)  # len(sides): expanded pixel by pixel
    tab = None  # per-pair table for the large triangles, gathered once per candidate pixel

    pix_per_view = views.nx * views.ny
    view_off = np.concatenate([[0], np.cumsum(pix_per_view)])
    # group by view so that each group's candidates fit the budget; a view is never split across
    # groups, so every z-buffer sees all of its view's triangles
    order = np.argsort(pv, kind="stable")
    view_cum = np.cumsum(np.bincount(pv, weights=counts, minlength=len(views)))
    group_of_view = (np.concatenate([[0], view_cum[:-1]]) // CANDIDATE_BUDGET).astype(np.int64)
    tri_group = group_of_view[pv[order]]
    bounds = np.concatenate([[0], np.nonzero(np.diff(tri_group))[0] + 1, [len(order)]])
    grids = []
    for side in sides:
        gy, gx = np.divmod(np.arange(side * side), side)
        grids.append((gx[:, None], gy[:, None]))
    for g0, g1 in zip(bounds[:-1], bounds[1:]):
        gsel = order[g0:g1]
        gsel = gsel[counts[gsel] > 0]
        if len(gsel) == 0:
            continue
        parts = []
        cls = size_class[gsel]
        for c_id, (offs_x, offs_y) in enumerate(grids):
            ss = gsel[cls == c_id]
            if len(ss) == 0:
                continue
            xc = (ix0[ss] + offs_x) + 0.5  # exact: integers and halves
            yc = (iy0[ss] + offs_y) + 0.5
            f0 = EA0[ss] * xc + EB0[ss] * yc + EC0[ss]
            f1 = EA1[ss] * xc + EB1[ss] * yc + EC1[ss]
            f2 = EA2[ss] * xc + EB2[ss] * yc + EC2[ss]
            m = (offs_x < bw[ss]) & (offs_y < bh[ss])
            m &= (f0 >= T0[ss]) & (f1 >= T1[ss]) & (f2 >= T2[ss])
            k, j = np.nonzero(m)
            sj = ss[j]
            parts.append((sj, ix0[sj] + offs_x[k, 0], iy0[sj] + offs_y[k, 0],
                          f0[k, j] * Q0[sj] + f1[k, j] * Q1[sj] + f2[k, j] * Q2[sj]))
        # larger triangles: every pixel centre of the bounding box
        sl = gsel[cls == len(sides)]
        if len(sl):
            c = counts[sl]
            tot = int(c.sum())
            ti = np.repeat(np.arange(len(sl)), c)
            local = np.arange(tot) - np.repeat(np.cumsum(c) - c, c)
            s_ = sl[ti]
            iy_l, ix_l = np.divmod(local, bw[s_])
            ix = ix0[s_] + ix_l
            iy = iy0[s_] + iy_l
            xc, yc = ix + 0.5, iy + 0.5
            if tab is None:
                tab = np.stack(coef)
            g = np.take(tab, s_, axis=1)
            f0 = g[0] * xc + g[1] * yc + g[2]
            f1 = g[5] * xc + g[6] * yc + g[7]
            f2 = g[10] * xc + g[11] * yc + g[12]
            inside = (f0 >= g[3]) & (f1 >= g[8]) & (f2 >= g[13])
            depth = f0 * g[4] + f1 * g[9] + f2 * g[14]
            parts.append((s_[inside], ix[inside], iy[inside], depth[inside]))
        if not parts:
            continue
        s_, ix, iy, depth = (np.concatenate(z) for z in zip(*parts)) if len(parts) > 1 else parts[0]
        if len(s_) == 0:
            continue
        v = pv[s_]
        base = int(view_off[pv[gsel].min()])
        lp = view_off[v] - base + iy * views.nx[v] + ix
        zbuf = np.full(int(lp.max()) + 1, -np.inf)
        np.maximum.at(zbuf, lp, depth)
        zc = zbuf[lp]
        win = depth >= zc
        # exact depth ties that survive the fill rule (coincident triangles): one owner per pixel
        cand = np.nonzero(win)[0]
        owner = np.full(len(zbuf), -1, dtype=np.int64)
        owner[lp[cand]] = cand
        win[cand] = owner[lp[cand]] == cand
        src_pair = src[s_]
        if not hybrid:
            wv, wi, wj = v[win], ix[win], iy[win]
            win_w += np.bincount(src_pair[win], weights=weight_fn(wv, wi, wj), minlength=npairs)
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
        vlo, vhi = int(pv[gsel].min()), int(pv[gsel].max())
        p0, p1 = np.searchsorted(pair_view, [vlo, vhi + 1])
        _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near_v, np.arange(p0, p1), in_n,
                       zbuf, base, view_off, cen_vis)
    if hybrid:
        # pairs in views without any candidate: no z-buffer there, the centroid is visible if in view
        _centroid_test(views, qv, tri_idx, pair_view, pair_tri, near_v, None, in_n, None, 0,
                       view_off, cen_vis)
    return PairStats(win_w, in_w, in_n, win_n, cen_vis)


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
