"""Global lines: where the light of a set of source triangles (a lamp's patches) lands first.

    jobs = line_jobs(corners, n_sources, directions, pixels, workers)
    counts = [lines_job(j) for j in jobs]                      # or through core/pool.Runner
    t = merge_lines(counts, n_sources)                         # LineTransfers

Bundles of parallel lines (transillumination, Sbert 1993; global lines, Neumann, Neumann,
Szirmay-Kalos & Purgathofer 1995) through the sources' bounding box: one orthographic view per
direction d of a hemisphere (formfactors/ortho.ortho_views, square pixels of side 2 R / pixels),
every triangle of the scene rasterised into it with every depth layer kept (raster.fragments), the
fragments of each pixel sorted along d. A pixel is a line, and along it each source triangle whose
front faces +d (-d) sends its light to the next fragment in +d (-d), front side hit when that one
faces back against the light, or to nothing (escaped) when there is none. Each view so serves d and
-d, and every line is a sample of the same measure: the flux from i to j of a Lambertian source of
radiance L is L x (line cross-section) x (solid angle) summed over the lines from i to j (the
measure of lines, Santalo 1976), so its fraction of what i emits is

    F_ij = count_ij x dA x dw / (pi A_i),   dA = pixel area, dw = 2 pi / directions.

The counts of one source over all its targets and the sky sum to A_i x directions / (2 dA) on
average (Cauchy's projected area); merge_lines keeps the counts, and the fractions a solve uses
are count_ij / count_i, so that each source's light is split exactly (its row sums to 1, to
rounding, whatever the lines' quadrature error). The lines depend on the geometry only: identical
lamps with identical surroundings get identical rows; a lamp's self-exchange is the lamp alone.
Cost: directions x (triangles + fragments), not sources x targets.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..core.constants import ORTHO_PAIR_BUDGET
from ..core.mesh import bounding_sphere, triangle_geometry
from .ortho import ortho_views
from .raster import fragments

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
TIE = 1e-9  # fragments of one pixel closer than this (relative depth) touch (interpolation rounds at 1e-15)


def hemisphere_directions(k: int) -> np.ndarray:
    """k unit vectors spread evenly over the hemisphere z > 0 (a Fibonacci lattice, Gonzalez 2010:
    equal-area bands in z, golden-angle steps in azimuth); with their opposites they cover the
    sphere, each of solid angle 2 pi / k."""
    i = np.arange(k) + 0.5
    z = i / k
    r = np.sqrt(1.0 - z * z)
    phi = GOLDEN_ANGLE * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


class LinesJob(NamedTuple):
    vertices: np.ndarray  # (V, 3) recentred on the sources' bounding sphere, the sources' first
    tri_idx: np.ndarray  # (T, 3), the sources' first
    n_source_vertices: int
    n_sources: int
    normals: np.ndarray  # (T, 3) unit
    directions: np.ndarray  # (D, 3) this job's directions
    index0: int  # the first direction's index in the whole set (the pixel grid's offset sequence)
    radius: float  # the sources' bounding radius
    depth_radius: float  # bounds |vertex| of every vertex
    pixels: int


class LineCounts(NamedTuple):
    key: np.ndarray  # (K,) int64: (src x (T + 1) + dst + 1) x 2 + back, distinct
    count: np.ndarray  # (K,) lines of each


@dataclass(frozen=True)
class LineTransfers:
    src: np.ndarray  # (K,) source triangle, 0 .. n_sources - 1
    dst: np.ndarray  # (K,) triangle hit first; -1: nothing (escaped)
    back: np.ndarray  # (K,) bool: dst hit on its back side
    count: np.ndarray  # (K,) lines
    total: np.ndarray  # (n_sources,) lines per source, all targets and the sky
    expected: np.ndarray  # (n_sources,) A_i x directions / (2 pixel area): total's mean
    directions: int
    pixels: int

    def fractions(self) -> np.ndarray:
        """(K,) count / total of its source: each source's split, summing to 1 (0 lines: none)."""
        t = self.total[self.src]
        return np.where(t > 0, self.count / np.where(t > 0, t, 1.0), 0.0)


def line_jobs(corners: np.ndarray, n_sources: int, directions: int, pixels: int, workers: int = 1) -> list:
    """LinesJobs over hemisphere_directions(directions), sources = corners[:n_sources] (module
    docstring), cut into about 4 x workers jobs (at least one direction each)."""
    src_v, src_inv = np.unique(corners[:n_sources].reshape(-1, 3), axis=0, return_inverse=True)
    oth_v, oth_inv = np.unique(corners[n_sources:].reshape(-1, 3), axis=0, return_inverse=True)
    centre, radius = bounding_sphere(src_v)
    verts = np.concatenate([src_v, oth_v]) - centre
    tri = np.concatenate([src_inv.reshape(-1, 3), oth_inv.reshape(-1, 3) + len(src_v)])
    _, normals, _ = triangle_geometry(verts[tri])
    dirs = hemisphere_directions(directions)
    depth_radius = float(np.sqrt((verts ** 2).sum(1).max()))
    cuts = np.unique(np.linspace(0, directions, min(directions, max(1, 4 * workers)) + 1).round().astype(int))
    return [LinesJob(verts, tri, len(src_v), n_sources, normals, dirs[a:b], int(a), float(radius), depth_radius,
                     int(pixels)) for a, b in zip(cuts[:-1], cuts[1:])]


def lines_job(job: LinesJob) -> LineCounts:
    """The lines of one job's directions, counted per (source, first hit, side)."""
    verts, tri, nsv, ns, normals, dirs, index0, radius, depth_radius, n = job
    t_all = len(tri)
    keys = []
    batch = max(1, ORTHO_PAIR_BUDGET // max(t_all, 1))
    for s in range(0, len(dirs), batch):
        d = dirs[s:s + batch]
        views, qv, _ = ortho_views(d, verts, nsv, radius, n, depth_radius, index0 + s)
        pair_view = np.repeat(np.arange(len(d)), t_all)
        pair_tri = np.tile(np.arange(t_all), len(d))
        pair, view, ix, iy, depth = fragments(views, qv, tri, pair_view, pair_tri)
        if not len(pair):
            continue
        keys.append(_first_hits(pair_tri[pair], view, ix, iy, depth, views, normals, d, ns, t_all))
    if not keys:
        e = np.zeros(0, dtype=np.int64)
        return LineCounts(e, e)
    k, c = np.unique(np.concatenate(keys), return_counts=True)
    return LineCounts(k, c)


def _first_hits(tri, view, ix, iy, depth, views, normals, dirs, n_sources, t_all):
    """Keys (src x (T + 1) + dst + 1) x 2 + back of every source fragment's line segment (module
    docstring): the fragments of a pixel sorted by depth (which grows along d)."""
    pix = (np.cumsum(views.nx * views.ny) - views.nx * views.ny)[view] + iy * views.nx[view] + ix
    order = np.lexsort((depth, pix))
    tri, pix, view, depth = tri[order], pix[order], view[order], depth[order]
    s = np.einsum("ij,ij->i", normals[tri], dirs[view]) > 0  # faces +d (toward larger depth)
    # two surfaces that touch face to face (a lamp's cap on a ballast) lie at one depth up to
    # rounding: the one facing -d comes first along +d, so that the light of each passes into the
    # other's solid (absorbed there on a back side). That is the convention of the offset points
    # (patches.OFFSET_REL): a result point on the ballast's face lies just inside the lamp's cap and
    # sees none of its light; a photon tracer that starts its photons just off the surface does the same
    tie = np.nonzero((pix[1:] == pix[:-1]) & (depth[1:] - depth[:-1] <= TIE * np.abs(depth[1:]))
                     & s[:-1] & ~s[1:])[0]
    if len(tie):
        for a in (tri, s):
            a[tie], a[tie + 1] = a[tie + 1].copy(), a[tie].copy()
    same_next = np.zeros(len(pix), dtype=bool)
    same_next[:-1] = pix[1:] == pix[:-1]
    src = np.nonzero(tri < n_sources)[0]
    up = src[s[src]]  # emits toward +d: the next fragment of its pixel
    dn = src[~s[src]]  # emits toward -d: the previous one
    hit_up = same_next[up]
    hit_dn = np.zeros(len(dn), dtype=bool)
    hit_dn[dn > 0] = same_next[dn[dn > 0] - 1]
    dst = np.full(len(up) + len(dn), -1, dtype=np.int64)
    back = np.zeros(len(dst), dtype=bool)
    nu = len(up)
    j = up[hit_up] + 1
    dst[:nu][hit_up] = tri[j]
    back[:nu][hit_up] = s[j]  # a target facing +d is struck from behind by light going +d
    j = dn[hit_dn] - 1
    dst[nu:][hit_dn] = tri[j]
    back[nu:][hit_dn] = ~s[j]
    srcs = np.concatenate([tri[up], tri[dn]]).astype(np.int64)
    return (srcs * (t_all + 1) + dst + 1) * 2 + back


def merge_lines(counts, n_sources: int, corners: np.ndarray, directions: int, pixels: int) -> LineTransfers:
    """The jobs' LineCounts summed into LineTransfers (corners: all of them, as line_jobs had)."""
    t_all = len(corners)
    keys = np.concatenate([c.key for c in counts]) if counts else np.zeros(0, dtype=np.int64)
    cnt = np.concatenate([c.count for c in counts]) if counts else np.zeros(0, dtype=np.int64)
    k, inv = np.unique(keys, return_inverse=True)
    c = np.bincount(np.asarray(inv).ravel(), weights=cnt, minlength=len(k))
    back = (k % 2).astype(bool)
    rest = k // 2
    src, dst = rest // (t_all + 1), rest % (t_all + 1) - 1
    total = np.bincount(src, weights=c, minlength=n_sources)
    _, radius = bounding_sphere(np.unique(corners[:n_sources].reshape(-1, 3), axis=0))
    pixel_area = (2.0 * radius / pixels) ** 2
    area = triangle_geometry(corners[:n_sources])[2]
    return LineTransfers(src=src, dst=dst, back=back, count=c, total=total,
                         expected=area * directions / (2.0 * pixel_area), directions=directions, pixels=pixels)


def line_transfers(corners: np.ndarray, n_sources: int, directions: int, pixels: int) -> LineTransfers:
    """line_jobs, lines_job and merge_lines in this process."""
    jobs = line_jobs(corners, n_sources, directions, pixels)
    return merge_lines([lines_job(j) for j in jobs], n_sources, corners, directions, pixels)
