"""An independent Monte Carlo reference for scene illuminance: a small path tracer in plain numpy.

No code shared with `solver`. A scene is a list of triangles (corners (T, 3, 3), one-sided: the
front is the right-hand normal) with a diffuse reflectance per triangle and an exitance per
triangle (W/m2 or lm/m2; 0 for non-emitters). Irradiance at a point x with normal n:

    E(x) = integral over the hemisphere of L(w) cos(theta) dw,

estimated by paths with next-event estimation (Kajiya 1986; Pharr, Jakob & Humphreys, PBRT 3rd
ed. section 14.5): at every vertex (x itself, then each diffuse bounce) one point is sampled
uniformly on the emitters by area, its unoccluded contribution M/pi cos cos' / d^2 x total area
added (times the path throughput); the path continues in a cosine-distributed direction, whose
throughput factor for a Lambertian surface is rho (BRDF rho/pi over pdf cos/pi), with Russian
roulette after `min_bounces`. Emitters hit by a bounce ray add nothing (their light is counted by
the next-event estimate), so direct and indirect never double count. Back sides are black and
emit nothing. Returns the mean and the standard error of the mean per point, split into the direct
(first next-event) and indirect parts.
"""
from __future__ import annotations

import numpy as np

EPS = 1e-9


def _intersect(orig, dirs, v0, e1, e2):
    """Nearest hit (t, triangle index; -1 for none) of rays against all triangles (Moller &
    Trumbore 1997), vectorised over rays x triangles."""
    n = len(orig)
    best_t = np.full(n, np.inf)
    best_i = np.full(n, -1)
    step = max(1, 400_000 // max(len(v0), 1))
    for s in range(0, n, step):
        o, d = orig[s:s + step, None, :], dirs[s:s + step, None, :]
        p = np.cross(d, e2[None])
        det = (e1[None] * p).sum(-1)
        ok = np.abs(det) > 1e-14
        inv = 1.0 / np.where(ok, det, 1.0)
        tv = o - v0[None]
        u = (tv * p).sum(-1) * inv
        q = np.cross(tv, e1[None])
        v = (d * q).sum(-1) * inv
        t = (e2[None] * q).sum(-1) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > EPS)
        t = np.where(hit, t, np.inf)
        i = np.argmin(t, axis=1)
        tt = t[np.arange(len(i)), i]
        best_t[s:s + step] = tt
        best_i[s:s + step] = np.where(np.isfinite(tt), i, -1)
    return best_t, best_i


def _frame(n):
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(n, t1)


def _cosine_dirs(n, rng):
    u1, u2 = rng.random(len(n)), rng.random(len(n))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    t1, t2 = _frame(n)
    return (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2 + np.sqrt(1 - u1)[:, None] * n


class Scene:
    def __init__(self, corners, reflectance, exitance):
        self.c = np.asarray(corners, dtype=np.float64)
        self.v0 = self.c[:, 0]
        self.e1 = self.c[:, 1] - self.c[:, 0]
        self.e2 = self.c[:, 2] - self.c[:, 0]
        cr = np.cross(self.e1, self.e2)
        self.area = 0.5 * np.linalg.norm(cr, axis=1)
        self.normal = cr / (2 * self.area[:, None])
        self.rho = np.asarray(reflectance, dtype=np.float64)
        self.m = np.asarray(exitance, dtype=np.float64)
        self.emit = np.nonzero(self.m > 0)[0]
        w = self.m[self.emit] * self.area[self.emit]
        self.emit_p = w / w.sum()  # sample emitters by power
        self.power = w.sum()

    def _nee(self, x, n, rng):
        """One-sample next-event estimate of the direct irradiance at points x (normals n)."""
        k = self.emit[rng.choice(len(self.emit), size=len(x), p=self.emit_p)]
        a, b = rng.random(len(x)), rng.random(len(x))
        flip = a + b > 1
        a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
        y = self.v0[k] + a[:, None] * self.e1[k] + b[:, None] * self.e2[k]
        d = y - x
        dist = np.linalg.norm(d, axis=1)
        w = d / dist[:, None]
        cos_x = (w * n).sum(1)
        cos_y = -(w * self.normal[k]).sum(1)
        ok = (cos_x > 0) & (cos_y > 0)
        t, _ = _intersect(x[ok], w[ok], self.v0, self.e1, self.e2)
        vis = np.zeros(len(x), dtype=bool)
        vis[np.nonzero(ok)[0]] = t >= dist[ok] * (1 - 1e-7)
        # E = M/pi cos_x cos_y / d^2 dA, pdf of y = m_k A_k / power / A_k
        return np.where(vis, self.power / np.pi * cos_x * cos_y / dist ** 2, 0.0)

    def irradiance(self, points, normals, paths=4000, seed=1, min_bounces=3, max_bounces=60):
        """Per point: (E, standard error, E_direct, E_indirect)."""
        rng = np.random.default_rng(seed)
        pts = np.asarray(points, dtype=np.float64)
        nrm = np.asarray(normals, dtype=np.float64)
        nrm = nrm / np.linalg.norm(nrm, axis=1)[:, None]
        npt = len(pts)
        x = np.repeat(pts, paths, axis=0)
        n = np.repeat(nrm, paths, axis=0)
        owner = np.repeat(np.arange(npt), paths)
        direct = self._nee(x + 1e-7 * n, n, rng)
        indirect = np.zeros(len(x))
        thr = np.ones(len(x))
        alive = np.arange(len(x))
        for bounce in range(max_bounces):
            if len(alive) == 0:
                break
            d = _cosine_dirs(n[alive], rng)
            t, tri = _intersect(x[alive] + 1e-7 * n[alive], d, self.v0, self.e1, self.e2)
            hit = tri >= 0
            front = np.zeros(len(alive), dtype=bool)
            front[hit] = (d[hit] * self.normal[tri[hit]]).sum(1) < 0
            keep = front & (self.rho[np.where(hit, tri, 0)] > 0)
            alive, d, t, tri = alive[keep], d[keep], t[keep], tri[keep]
            y = x[alive] + 1e-7 * n[alive] + t[:, None] * d
            ny = self.normal[tri]
            thr[alive] *= self.rho[tri]
            if bounce >= min_bounces:  # Russian roulette with survival probability rho
                surv = rng.random(len(alive)) < self.rho[tri]
                thr[alive[surv]] /= self.rho[tri[surv]]
                alive, y, ny = alive[surv], y[surv], ny[surv]
            indirect[alive] += thr[alive] * self._nee(y + 1e-7 * ny, ny, rng)
            x[alive], n[alive] = y, ny
        tot = direct + indirect
        e = np.bincount(owner, weights=tot, minlength=npt) / paths
        ed = np.bincount(owner, weights=direct, minlength=npt) / paths
        ei = np.bincount(owner, weights=indirect, minlength=npt) / paths
        var = np.bincount(owner, weights=tot ** 2, minlength=npt) / paths - e ** 2
        return e, np.sqrt(np.maximum(var, 0) / paths), ed, ei
