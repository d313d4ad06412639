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
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite corners: dropped just below
        cross = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        edges2 = np.stack([((c[:, (k + 1) % 3] - c[:, k]) ** 2).sum(-1) for k in range(3)], axis=1)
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


def weld_index(vertices: np.ndarray) -> np.ndarray:
    """(V,) index of each vertex's first copy among vertices at bit-identical positions (-0.0 and
    0.0 count as equal): a lexicographic sort of the coordinates' bit patterns, cheaper than
    np.unique(axis=0)."""
    bits = np.ascontiguousarray(vertices + 0.0).view(np.int64).reshape(-1, 3)  # + 0.0: -0.0 -> 0.0
    order = np.lexsort((bits[:, 2], bits[:, 1], bits[:, 0]))
    sb = bits[order]
    new = np.ones(len(sb), dtype=bool)
    new[1:] = (sb[1:] != sb[:-1]).any(1)
    first = order[np.nonzero(new)[0]][np.cumsum(new) - 1]  # first copy (in sort order) per group
    out = np.empty(len(order), dtype=np.int64)
    out[order] = first
    return out


def _welded_triangles(mesh: Mesh) -> np.ndarray:
    """Triangles re-indexed so that vertices at identical positions share one index."""
    return weld_index(mesh.vertices)[mesh.triangles]


@dataclass(frozen=True)
class EdgeTopology:
    """Directed edges of the welded triangles: edge e = 3 t + k runs from corner k of triangle t to
    corner k + 1; twin[e] is the index of its reverse edge, -1 when there is none."""

    triangles: np.ndarray  # (T, 3) welded vertex indices
    start: np.ndarray  # (3T,)
    end: np.ndarray  # (3T,)
    twin: np.ndarray  # (3T,)
    manifold: bool  # no directed edge occurs twice


def edge_topology(mesh: Mesh) -> EdgeTopology:
    t = _welded_triangles(mesh)
    a, b = t.reshape(-1), t[:, [1, 2, 0]].reshape(-1)
    nv = np.int64(len(mesh.vertices))
    key = a * nv + b
    order = np.argsort(key)  # unique keys when manifold: a stable sort is not needed (and 5x slower)
    sk = key[order]
    manifold = not (sk[1:] == sk[:-1]).any()
    rev = b * nv + a
    pos = np.minimum(np.searchsorted(sk, rev), len(sk) - 1)
    twin = np.where((sk[pos] == rev) & (a != b), order[pos], -1)
    return EdgeTopology(t, a, b, twin, bool(manifold))


def is_closed(mesh: Mesh) -> bool:
    """True when the mesh is watertight and consistently oriented: every directed edge occurs once
    and its reverse occurs once (vertices at identical positions are welded first)."""
    top = edge_topology(mesh)
    return top.manifold and bool((top.twin >= 0).all())


def boundary_loops(top: EdgeTopology) -> list[np.ndarray] | None:
    """The mesh's holes: each a closed loop of welded vertex indices in the direction of its
    boundary edges (directed edges without a reverse). None when the boundary is not a set of
    simple loops (a vertex where two holes touch, a non-manifold edge)."""
    open_e = np.nonzero(top.twin < 0)[0]
    if not top.manifold:
        return None
    if len(open_e) == 0:
        return []
    a, b = top.start[open_e], top.end[open_e]
    if len(np.unique(a)) != len(a):
        return None
    nxt = np.full(int(max(a.max(), b.max())) + 1, -1, dtype=np.int64)
    nxt[a] = b
    seen = np.zeros(len(nxt), dtype=bool)
    loops = []
    for v0 in a:  # loops are few (tube ends), each walked once
        if seen[v0]:
            continue
        loop, v = [], int(v0)
        while not seen[v]:
            seen[v] = True
            loop.append(v)
            v = int(nxt[v])
            if v < 0:
                return None
        if v != v0:
            return None
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def cap_holes(mesh: Mesh, planarity: float = 1e-3, topology: EdgeTopology | None = None
              ) -> tuple[Mesh | None, str]:
    """Fans of triangles that close every hole of an open mesh, for use as non-emitting occluders,
    and the reason when they would not be safe.

    With one-sided emission a ray that enters a hole of an outward-oriented surface meets the back
    of the surface (which emits nothing) before any front face, so a lid on the hole changes
    nothing anyone outside sees, provided that: every hole is a simple loop, planar (every vertex
    within `planarity` x the loop's radius of its mean plane) and star-shaped around its centroid
    (so the fan lies in the hole), mesh and lids enclose a volume behind the emitting side
    (orientation 'outward': a flat sheet is not capped), and no ray can enter through one lid
    and leave through another (no lid lies on the inner side of another's plane: a straight tube
    open at both ends fails this). Returns (lids as a Mesh of fan triangles, "") or (None, reason).
    """
    top = topology if topology is not None else edge_topology(mesh)
    loops = boundary_loops(top)
    if loops is None:
        return None, "its boundary is not a set of simple loops"
    if not loops:
        return None, "it has no holes"
    v = mesh.vertices
    verts, tris, planes = [], [], []
    nv = 0
    for loop in loops:
        p = v[loop]
        c = p.mean(0)
        # the loop runs along boundary edges as the mesh's triangles do; the lid runs against them,
        # so its normal (Newell's area vector of the reversed loop) points out of the hole
        q, qn = p[::-1], np.roll(p[::-1], -1, axis=0)
        area_vec = 0.5 * np.cross(q - c, qn - c).sum(0)
        size = float(np.sqrt(((p - c) ** 2).sum(1)).max())
        norm = float(np.linalg.norm(area_vec))
        if len(loop) < 3 or norm <= 1e-12 * size * size:
            return None, "a hole has no area"
        n = area_vec / norm
        if np.abs((p - c) @ n).max() > planarity * size:
            return None, "a hole is not planar"
        fan = np.cross(q - c, qn - c) @ n
        if (fan <= 0).any():
            return None, "a hole is not star-shaped around its centre"
        k = len(loop)
        verts.append(np.concatenate([q, c[None]]))
        j = np.arange(k)
        tris.append(np.stack([np.full(k, k), j, (j + 1) % k], 1) + nv)
        planes.append((n, float(n @ c), size))
        nv += k + 1
    for i, (ni, oi, si) in enumerate(planes):
        for j, vj in enumerate(verts):
            if i != j and ((vj @ ni - oi) < -planarity * si).any():
                return None, "a ray could pass through the lamp from one hole to another"
    # each lid edge on the loop is the reverse of a boundary edge and the fan's spokes pair up, so
    # mesh + lids is closed by construction (tests/test_accuracy.py checks it with is_closed)
    lids = Mesh(np.concatenate(verts), np.concatenate(tris).astype(np.int64), None, mesh.name + "_lids")
    if orientation(Mesh(np.concatenate([v, lids.vertices]),
                        np.concatenate([mesh.triangles, lids.triangles + len(v)]))) != "outward":
        return None, "with lids it would not enclose a volume on its back side"  # a sheet, or inward
    return lids, ""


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
        with np.errstate(over="ignore"):  # counted in float first: a tiny size overflowed int64
            n_float = np.maximum(1.0, np.ceil(longest / max_edge_m - 1e-9))
            total = float((n_float ** 2).sum())
        if total > MAX_PATCHES:
            raise SolverError(f"{mesh.name}: patch size {max_edge_m:g} m would make {total:.3g} patches "
                              f"(limit {MAX_PATCHES}); choose a larger patch size")
        n_per = n_float.astype(np.int64)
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
