"""World-space triangle meshes as arrays: validation, cleaning, topology checks and patching.

A mesh is float64 vertices (V, 3) in metres and int64 triangles (T, 3). Patches are the small
triangles the solver integrates over: each mesh triangle is cut into n^2 similar triangles on a
uniform barycentric grid, n chosen per triangle so that no patch edge exceeds the target length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SolverError

# A triangle is degenerate when |e1 x e2| <= DEGENERATE_REL * (longest edge)^2, i.e. when the
# sine of its largest angle's supplement is below 1e-12: its normal would be numerically meaningless.
DEGENERATE_REL = 1e-12
MAX_PATCHES = 5_000_000


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in world space and metres."""

    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int64
    uv: np.ndarray | None = None  # (T, 3, 2) float64 per-corner texture coordinates, optional
    name: str = "mesh"

    @property
    def corners(self) -> np.ndarray:
        """(T, 3, 3) triangle corner positions."""
        return self.vertices[self.triangles]

    def transformed(self, scale: float = 1.0, offset=(0.0, 0.0, 0.0)) -> "Mesh":
        """The same mesh with vertices * scale + offset (unit conversion, recentring)."""
        v = self.vertices * float(scale) + np.asarray(offset, dtype=np.float64)
        return Mesh(v, self.triangles, self.uv, self.name)


@dataclass(frozen=True)
class CleanReport:
    """What mesh_from_arrays removed."""

    nonfinite_triangles: int = 0
    degenerate_triangles: int = 0
    unreferenced_vertices: int = 0
    duplicate_triangles: int = 0

    @property
    def changed(self) -> bool:
        return bool(self.nonfinite_triangles or self.degenerate_triangles or self.unreferenced_vertices
                    or self.duplicate_triangles)

    def __str__(self) -> str:
        if not self.changed:
            return "mesh clean"
        return (f"removed {self.nonfinite_triangles} triangles with NaN/inf coordinates, "
                f"{self.degenerate_triangles} zero-area triangles, "
                f"{self.duplicate_triangles} duplicate triangles, "
                f"{self.unreferenced_vertices} unreferenced vertices")


def mesh_from_arrays(vertices, triangles, uv=None, name: str = "mesh") -> tuple[Mesh, CleanReport]:
    """Validate and clean a triangle mesh.

    Triangles with a non-finite corner or zero area, and repeated copies of a triangle, are dropped,
    unreferenced vertices removed, and the counts returned in a CleanReport. Raises SolverError for arrays of the wrong shape,
    out-of-range indices, or a mesh with no usable triangle left.
    """
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] != 3:
        raise SolverError(f"{name}: vertices must have shape (V, 3), got {v.shape}")
    if t.size == 0:
        raise SolverError(f"{name}: the mesh has no triangles")
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise SolverError(f"{name}: triangles must be integers of shape (T, 3), got {t.dtype} {t.shape}")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(v):
        raise SolverError(f"{name}: triangle indices out of range 0..{len(v) - 1}")
    uvc = None
    if uv is not None:
        uvc = np.asarray(uv, dtype=np.float64)
        if uvc.shape != (len(t), 3, 2):
            raise SolverError(f"{name}: uv must have shape (T, 3, 2), got {uvc.shape}")

    c = v[t]
    finite = np.isfinite(c).all(axis=(1, 2))
    n_nonfinite = int((~finite).sum())
    cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    edges2 = np.stack([((c[:, (k + 1) % 3] - c[:, k]) ** 2).sum(-1) for k in range(3)], axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        good = finite & (np.linalg.norm(cross, axis=1) > DEGENERATE_REL * edges2.max(axis=1))
    n_degenerate = int((finite & ~good).sum())
    t = t[good]
    if uvc is not None:
        uvc = uvc[good]
    if len(t) == 0:
        raise SolverError(f"{name}: no triangle with non-zero area and finite coordinates")
    # a triangle given twice (same corners, same winding) would emit twice: keep the first copy.
    # Back-to-back pairs (opposite winding) are two surfaces and stay.
    _, weld = np.unique(v, axis=0, return_inverse=True)
    wt = weld.reshape(-1)[t]
    first = np.argmin(wt, axis=1)
    canon = np.take_along_axis(wt, (first[:, None] + np.arange(3)[None, :]) % 3, axis=1)
    _, keep = np.unique(canon, axis=0, return_index=True)
    n_dup = len(t) - len(keep)
    if n_dup:
        keep = np.sort(keep)
        t = t[keep]
        if uvc is not None:
            uvc = uvc[keep]
    used = np.zeros(len(v), dtype=bool)
    used[t.ravel()] = True
    n_unref = int((~used).sum())
    if n_unref:
        remap = np.cumsum(used) - 1
        v = v[used]
        t = remap[t]
    report = CleanReport(n_nonfinite, n_degenerate, n_unref, n_dup)
    return Mesh(np.ascontiguousarray(v), np.ascontiguousarray(t), uvc, name), report


def triangle_geometry(corners: np.ndarray):
    """Centroids (T, 3), unit normals (T, 3) (right-hand rule on the corner order) and areas (T,)."""
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normals = cross / np.where(norm > 0, norm, 1.0)[:, None]
    return corners.mean(axis=1), normals, 0.5 * norm


def _welded_triangles(mesh: Mesh) -> np.ndarray:
    """Triangles re-indexed so that vertices at identical positions share one index."""
    _, inverse = np.unique(mesh.vertices, axis=0, return_inverse=True)
    return inverse.reshape(-1)[mesh.triangles]


def is_closed(mesh: Mesh) -> bool:
    """True when the mesh is watertight and consistently oriented: every directed edge occurs once
    and its reverse occurs once (vertices at identical positions are welded first)."""
    t = _welded_triangles(mesh)
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    directed = directed[directed[:, 0] != directed[:, 1]]
    uniq, counts = np.unique(directed, axis=0, return_counts=True)
    if (counts != 1).any():
        return False
    reverse = uniq[:, ::-1]
    # every reversed edge must also be present
    key = lambda a: a[:, 0] * (int(t.max()) + 1) + a[:, 1]  # noqa: E731
    return bool(np.isin(key(reverse), key(uniq)).all())


def orientation(mesh: Mesh) -> str:
    """'outward', 'inward' or 'undetermined' (flat or too open to tell).

    Uses the divergence theorem: sum over triangles of area * n . (centroid - c) / 3 is the
    enclosed volume (> 0 for outward normals) for a closed mesh, and close to it for a mesh with
    small openings such as a lamp tube without end caps.
    """
    cen, nrm, area = triangle_geometry(mesh.corners)
    c = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    vol = float((area * np.einsum("ij,ij->i", nrm, cen - c)).sum() / 3.0)
    size = float(np.linalg.norm(mesh.vertices.max(0) - mesh.vertices.min(0)))
    total = float(area.sum())
    # |vol| below 1 % of (area * size / 3) means the surface is essentially flat or open.
    if total == 0 or abs(vol) < 0.01 * total * size / 3.0:
        return "undetermined"
    return "outward" if vol > 0 else "inward"


@dataclass(frozen=True)
class Patches:
    """Triangular patches cut from a mesh."""

    corners: np.ndarray  # (P, 3, 3)
    centroids: np.ndarray  # (P, 3)
    normals: np.ndarray  # (P, 3) unit
    areas: np.ndarray  # (P,) m^2
    parent: np.ndarray  # (P,) index of the mesh triangle each patch was cut from
    uv: np.ndarray | None = None  # (P, 3, 2) per-corner texture coordinates

    def __len__(self) -> int:
        return len(self.areas)


def _subdivision_template(n: int) -> np.ndarray:
    """(n^2, 3, 2) barycentric (s, t) corners of the n^2 similar sub-triangles of a triangle;
    point = v0 + s (v1 - v0) + t (v2 - v0). Every sub-triangle keeps the parent's orientation."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = (i + j) <= n - 1
    iu, ju = i[up], j[up]
    tri_up = np.stack([np.stack([iu, ju], -1), np.stack([iu + 1, ju], -1), np.stack([iu, ju + 1], -1)], 1)
    dn = (i + j) <= n - 2
    idn, jdn = i[dn], j[dn]
    tri_dn = np.stack([np.stack([idn + 1, jdn], -1), np.stack([idn + 1, jdn + 1], -1),
                       np.stack([idn, jdn + 1], -1)], 1)
    return np.concatenate([tri_up, tri_dn]).astype(np.float64) / n


def make_patches(mesh: Mesh, max_edge_m: float | None = None) -> Patches:
    """Cut every triangle into n^2 similar patches, n = ceil(longest edge / max_edge_m).

    Without max_edge_m the patches are the mesh's own triangles.
    """
    corners = mesh.corners
    if max_edge_m is None:
        n_per = np.ones(len(corners), dtype=np.int64)
    else:
        if not np.isfinite(max_edge_m) or max_edge_m <= 0:
            raise SolverError(f"patch size must be a positive length, got {max_edge_m}")
        longest = np.sqrt(np.max([((corners[:, (k + 1) % 3] - corners[:, k]) ** 2).sum(-1)
                                  for k in range(3)], axis=0))
        n_per = np.maximum(1, np.ceil(longest / max_edge_m - 1e-9)).astype(np.int64)
        total = int((n_per.astype(np.float64) ** 2).sum())
        if total > MAX_PATCHES:
            raise SolverError(f"{mesh.name}: patch size {max_edge_m:g} m would make {total} patches "
                              f"(limit {MAX_PATCHES}); choose a larger patch size")
    out_c, out_p, out_uv = [], [], []
    for n in np.unique(n_per):
        sel = np.nonzero(n_per == n)[0]
        tpl = _subdivision_template(int(n))  # (k, 3, 2)
        c = corners[sel]
        e1 = (c[:, 1] - c[:, 0])[:, None, None, :]
        e2 = (c[:, 2] - c[:, 0])[:, None, None, :]
        sub = c[:, 0][:, None, None, :] + tpl[None, :, :, 0:1] * e1 + tpl[None, :, :, 1:2] * e2
        out_c.append(sub.reshape(-1, 3, 3))
        out_p.append(np.repeat(sel, len(tpl)))
        if mesh.uv is not None:
            u = mesh.uv[sel]
            f1 = (u[:, 1] - u[:, 0])[:, None, None, :]
            f2 = (u[:, 2] - u[:, 0])[:, None, None, :]
            subuv = u[:, 0][:, None, None, :] + tpl[None, :, :, 0:1] * f1 + tpl[None, :, :, 1:2] * f2
            out_uv.append(subuv.reshape(-1, 3, 2))
    parent = np.concatenate(out_p)
    order = np.argsort(parent, kind="stable")  # patches of one triangle stay together, in mesh order
    pc = np.concatenate(out_c)[order]
    cen, nrm, area = triangle_geometry(pc)
    uvp = np.concatenate(out_uv)[order] if out_uv else None
    return Patches(pc, cen, nrm, area, parent[order], uvp)


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere containing all points: centre of the bounding box, radius to the farthest point."""
    c = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return c, float(np.sqrt(((points - c) ** 2).sum(-1).max()))
