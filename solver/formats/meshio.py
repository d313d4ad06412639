"""Mesh and point files: OBJ, PLY, STL and 3DS in, OBJ out, receiver CSV in, result CSV out.

read_mesh_report is the one place every command reads a mesh through (emitters, occluders, receiver
meshes, scene and sweep files); it picks the reader by the file's suffix. STL (stl.py) and 3DS
(tds.py) store float32 vertices, STL as an unindexed triangle soup: their vertices are welded
(weld_vertices, within WELD_REL of the bounding-box diagonal) so that closedness, orientation and
patching work as for an indexed mesh. STL facet normals stored in the file are compared with the
triangles' winding; the winding is what is used, disagreements are reported.

Every writer goes through formats/output.py (atomic_write): the data is written to a temporary file
in the target's folder and renamed over the target only when writing succeeded, so a failed or
interrupted run never leaves a half-written (or any new) file behind.

Lengths in files are converted to metres with unit = "m" | "cm" | "mm".
"""
from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..core.constants import COORDINATE_MAX_M
from ..core.errors import SolverError
from ..core.mesh import CleanReport, Mesh, mesh_from_arrays
from .numbers import strict_number_tokens
from .output import atomic_write, write_text  # noqa: F401 (atomic_write: formats/png.py, addon/results.py)
from .stl import read_stl
from .tds import read_3ds

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
POINTS_HEADER = ("x", "y", "z", "nx", "ny", "nz")
POINTS_DELIMITERS = (";", "\t", ",")  # tried in this order on the header line
RESULT_HEADER = "x,y,z,nx,ny,nz,E"
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".3ds")
# Vertices of STL / 3DS files closer than about this fraction of the bounding-box diagonal are one
# vertex. float32 keeps 24 bits (relative step 6e-8), so copies of one vertex that an exporter
# rounded separately differ by a few 1e-8 of the coordinates; 1e-6 of the diagonal welds those with
# a margin, and is 0.2 um on a 0.2 m lamp, far below any feature that matters for light.
WELD_REL = 1e-6


def unit_scale(unit: str) -> float:
    """Metres per file unit."""
    try:
        return UNITS[unit]
    except (KeyError, TypeError):
        raise SolverError(f"unknown length unit {unit!r}; choose one of {', '.join(UNITS)}") from None


# ---------------------------------------------------------------------------------------------
# atomic writes: formats/output.py (atomic_write is kept importable from here)


def _write_text(path, text: str) -> None:
    write_text(path, text)


# ---------------------------------------------------------------------------------------------
# reading helpers


def read_bytes(path) -> bytes:
    p = Path(path)
    if not p.exists():
        raise SolverError(f"{p}: file not found")
    if p.is_dir():
        raise SolverError(f"{p}: is a folder, not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SolverError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if not data.strip():
        raise SolverError(f"{p}: file is empty")
    return data


def decode(data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _floats(path, tokens: list[str], what: str) -> np.ndarray:
    odd = strict_number_tokens(tokens)
    if odd is not None:
        raise SolverError(f"{path}: {what}: {odd!r} is not a number")
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise SolverError(f"{path}: {what}: {bad!r} is not a number") from None


def _is_float(text: str) -> bool:
    try:
        float(text)
        return strict_number_tokens([text]) is None
    except ValueError:
        return False


def _triangulate(polys: np.ndarray) -> np.ndarray:
    """(F, n) polygons -> (F * (n - 2), 3) fan triangles (i0, i_k, i_k+1); polygon order kept."""
    n = polys.shape[1]
    k = np.arange(1, n - 1)
    tri = np.stack([np.repeat(polys[:, :1], n - 2, axis=1), polys[:, k], polys[:, k + 1]], axis=-1)
    return tri.reshape(-1, 3)


# ---------------------------------------------------------------------------------------------
# OBJ


def _obj_index(path, lineno, token: str, count: int, what: str) -> int:
    """OBJ indices are 1-based; negative ones count back from the last element defined so far."""
    try:
        if strict_number_tokens([token]) is not None:
            raise ValueError(token)
        i = int(token)
    except ValueError:
        raise SolverError(f"{path}: line {lineno}: bad {what} index {token!r}") from None
    if i > 0 and i <= count:
        return i - 1
    if i < 0 and -i <= count:
        return count + i
    raise SolverError(f"{path}: line {lineno}: {what} index {i} out of range (1..{count} defined so far)")


def _read_obj(path, text: str):
    v_tok: list[str] = []
    vt_tok: list[str] = []
    faces: list[list[int]] = []
    face_uv: list[list[int] | None] = []
    nv = nvt = 0
    pending = ""
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = pending + raw.split("#", 1)[0]
        if line.endswith("\\"):  # line continuation
            pending = line[:-1] + " "
            continue
        pending = ""
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            if len(parts) < 4:
                raise SolverError(f"{path}: line {lineno}: a vertex needs x y z")
            v_tok.extend(parts[1:4])
            nv += 1
        elif key == "vt":
            if len(parts) < 3:
                raise SolverError(f"{path}: line {lineno}: a texture coordinate needs u v")
            vt_tok.extend(parts[1:3])
            nvt += 1
        elif key == "f":
            corners = parts[1:]
            if len(corners) < 3:
                raise SolverError(f"{path}: line {lineno}: a face needs at least 3 corners")
            vi, ti = [], []
            for c in corners:
                sub = c.split("/")
                vi.append(_obj_index(path, lineno, sub[0], nv, "vertex"))
                if len(sub) > 1 and sub[1]:
                    ti.append(_obj_index(path, lineno, sub[1], nvt, "texture"))
            faces.append(vi)
            face_uv.append(ti if len(ti) == len(vi) else None)
        # vn, o, g, s, usemtl, mtllib, l, p and anything else: ignored
    if nv == 0:
        raise SolverError(f"{path}: no vertices")
    if not faces:
        raise SolverError(f"{path}: no faces")
    verts = _floats(path, v_tok, "vertex coordinate").reshape(-1, 3)
    have_uv = all(t is not None for t in face_uv)
    uv_all = _floats(path, vt_tok, "texture coordinate").reshape(-1, 2) if have_uv else None
    # triangulate per polygon size, then restore file order
    sizes = np.array([len(f) for f in faces])
    tri_parts, uv_parts, order_parts = [], [], []
    first_tri = np.concatenate([[0], np.cumsum(sizes - 2)])[:-1]
    for n in np.unique(sizes):
        sel = np.nonzero(sizes == n)[0]
        polys = np.array([faces[i] for i in sel], dtype=np.int64)
        tri_parts.append(_triangulate(polys))
        # output position of each triangle: the face's first triangle + k
        order_parts.append((first_tri[sel][:, None] + np.arange(n - 2)[None, :]).ravel())
        if have_uv:
            uvi = np.array([face_uv[i] for i in sel], dtype=np.int64)
            uv_parts.append(_triangulate(uvi))
    pos = np.concatenate(order_parts)
    tris = np.empty((len(pos), 3), dtype=np.int64)
    tris[pos] = np.concatenate(tri_parts)
    uv = None
    if have_uv:
        uvi = np.empty((len(pos), 3), dtype=np.int64)
        uvi[pos] = np.concatenate(uv_parts)
        uv = uv_all[uvi]
    return verts, tris, uv


# ---------------------------------------------------------------------------------------------
# PLY

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_UV_NAMES = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))


def _ply_type(path, name: str) -> str:
    try:
        return _PLY_TYPES[name]
    except KeyError:
        raise SolverError(f"{path}: unknown PLY property type {name!r}") from None


def _parse_ply_header(path, data: bytes):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise SolverError(f"{path}: not a PLY file (no 'ply' ... 'end_header' header)")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    header = data[:end].decode("latin-1").splitlines()
    fmt = None
    elements = []  # [name, count, [(prop name, dtype) | (prop name, (count dtype, item dtype))]]
    for line in header[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1] if len(parts) > 1 else None
        elif parts[0] == "element":
            try:
                elements.append([parts[1], int(parts[2]), []])
            except (IndexError, ValueError):
                raise SolverError(f"{path}: bad PLY element line {line!r}") from None
        elif parts[0] == "property":
            if not elements:
                raise SolverError(f"{path}: PLY property before any element")
            if len(parts) >= 5 and parts[1] == "list":
                elements[-1][2].append((parts[4], (_ply_type(path, parts[2]), _ply_type(path, parts[3]))))
            elif len(parts) >= 3:
                elements[-1][2].append((parts[2], _ply_type(path, parts[1])))
            else:
                raise SolverError(f"{path}: bad PLY property line {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise SolverError(f"{path}: unsupported PLY format {fmt!r} (ascii, binary_little_endian, "
                          f"binary_big_endian)")
    return fmt, elements, body_start


def _ply_ascii(path, elements, body: str):
    lines = [ln for ln in body.splitlines() if ln.strip()]
    at = 0
    out = {}
    for name, count, props in elements:
        chunk = lines[at:at + count]
        if len(chunk) < count:
            raise SolverError(f"{path}: PLY element {name!r} has {len(chunk)} of {count} rows")
        at += count
        if all(not isinstance(t, tuple) for _, t in props):
            if count == 0:
                out[name] = {p: np.zeros(0) for p, _ in props}
                continue
            try:
                arr = np.loadtxt(chunk, dtype=np.float64, ndmin=2)
            except ValueError:
                raise SolverError(f"{path}: PLY element {name!r}: rows are not all numbers of the same "
                                  f"length") from None
            if arr.shape[1] != len(props):
                raise SolverError(f"{path}: PLY element {name!r}: rows have {arr.shape[1]} values, the "
                                  f"header declares {len(props)}")
            out[name] = {p: arr[:, i] for i, (p, _) in enumerate(props)}
        else:
            out[name] = _ply_ascii_lists(path, name, props, chunk)
    return out


def _ply_ascii_lists(path, name, props, rows):
    """Elements with list properties (faces): vectorised when the element is a single list and
    every row has the same length (all triangles, or all quads), else walked row by row."""
    tokens = [r.split() for r in rows]
    odd = strict_number_tokens([t for row in tokens for t in row])
    if odd is not None:
        raise SolverError(f"{path}: PLY element {name!r}: {odd!r} is not a number")
    if len(props) == 1 and len({len(t) for t in tokens}) == 1:
        try:
            arr = np.array(tokens, dtype=np.float64)
        except ValueError:
            raise SolverError(f"{path}: PLY element {name!r}: non-numeric value") from None
        if (arr[:, 0] != arr.shape[1] - 1).any():
            raise SolverError(f"{path}: PLY element {name!r}: list length does not match its count")
        return {props[0][0]: arr[:, 1:].astype(np.int64)}
    cols = {p: [] for p, _ in props}
    for r, tok in enumerate(tokens):
        at = 0
        try:
            for p, t in props:
                if isinstance(t, tuple):
                    n = int(float(tok[at]))
                    vals = [float(x) for x in tok[at + 1:at + 1 + n]]
                    if len(vals) != n:
                        raise IndexError
                    cols[p].append(vals)
                    at += 1 + n
                else:
                    cols[p].append(float(tok[at]))
                    at += 1
        except (IndexError, ValueError):
            raise SolverError(f"{path}: PLY element {name!r}, row {r + 1}: malformed") from None
    return cols


def _ply_binary(path, elements, data: bytes, start: int, endian: str):
    out = {}
    at = start
    for name, count, props in elements:
        if all(not isinstance(t, tuple) for _, t in props):
            dt = np.dtype([(p, endian + t) for p, t in props])
            need = dt.itemsize * count
            if at + need > len(data):
                raise SolverError(f"{path}: PLY file is truncated in element {name!r}")
            arr = np.frombuffer(data, dtype=dt, count=count, offset=at)
            at += need
            out[name] = {p: arr[p].astype(np.float64) for p, _ in props}
            continue
        # Elements with lists: try the common case of one fixed list length (all triangles or all
        # quads), vectorised; otherwise walk the rows.
        parsed = _ply_binary_fixed(data, at, count, props, endian)
        if parsed is None:
            parsed = _ply_binary_walk(path, name, data, at, count, props, endian)
        out[name], at = parsed
    return out


def _ply_binary_fixed(data, at, count, props, endian):
    """Vectorised read of a binary element whose lists all have the length of the first row's
    (e.g. all triangles); None when that does not hold."""
    if count == 0:
        return None
    probe, fields, lengths = at, [], {}
    for p, t in props:
        if isinstance(t, tuple):
            ct, it = np.dtype(endian + t[0]), np.dtype(endian + t[1])
            if probe + ct.itemsize > len(data):
                return None
            n = int(np.frombuffer(data, dtype=ct, count=1, offset=probe)[0])
            if n <= 0:
                return None
            lengths[p] = n
            fields += [(p + "#n", ct), (p, it, (n,))]
            probe += ct.itemsize + n * it.itemsize
        else:
            dt = np.dtype(endian + t)
            fields.append((p, dt))
            probe += dt.itemsize
    dt = np.dtype(fields)
    if at + dt.itemsize * count > len(data):
        return None
    arr = np.frombuffer(data, dtype=dt, count=count, offset=at)
    if any((arr[p + "#n"].astype(np.int64) != n).any() for p, n in lengths.items()):
        return None
    cols = {p: arr[p].reshape(count, -1).astype(np.float64) if p in lengths else arr[p].astype(np.float64)
            for p, _ in props}
    return cols, at + dt.itemsize * count


def _ply_binary_walk(path, name, data, at, count, props, endian):
    cols = {p: [] for p, _ in props}
    for _ in range(count):
        for p, t in props:
            if isinstance(t, tuple):
                ct, it = np.dtype(endian + t[0]), np.dtype(endian + t[1])
                if at + ct.itemsize > len(data):
                    raise SolverError(f"{path}: PLY file is truncated in element {name!r}")
                n = int(np.frombuffer(data, dtype=ct, count=1, offset=at)[0])
                at += ct.itemsize
                if at + n * it.itemsize > len(data):
                    raise SolverError(f"{path}: PLY file is truncated in element {name!r}")
                cols[p].append(np.frombuffer(data, dtype=it, count=n, offset=at).astype(np.float64))
                at += n * it.itemsize
            else:
                dt = np.dtype(endian + t)
                if at + dt.itemsize > len(data):
                    raise SolverError(f"{path}: PLY file is truncated in element {name!r}")
                cols[p].append(float(np.frombuffer(data, dtype=dt, count=1, offset=at)[0]))
                at += dt.itemsize
    return cols, at


def _read_ply(path, data: bytes):
    fmt, elements, start = _parse_ply_header(path, data)
    if fmt == "ascii":
        body = data[start:].decode("latin-1")
        els = _ply_ascii(path, elements, body)
    else:
        els = _ply_binary(path, elements, data, start, "<" if fmt == "binary_little_endian" else ">")
    vert = els.get("vertex")
    if vert is None or not all(k in vert for k in "xyz"):
        raise SolverError(f"{path}: PLY file has no vertex element with x, y, z")
    verts = np.stack([np.asarray(vert[k], dtype=np.float64) for k in "xyz"], axis=1)
    if len(verts) == 0:
        raise SolverError(f"{path}: no vertices")
    face = els.get("face")
    key = None if face is None else next((k for k in ("vertex_indices", "vertex_index") if k in face), None)
    if key is None or len(face[key]) == 0:
        raise SolverError(f"{path}: no faces (element 'face' with list 'vertex_indices')")
    lists = face[key]
    if isinstance(lists, np.ndarray):
        if lists.shape[1] < 3:
            raise SolverError(f"{path}: a face needs at least 3 corners")
        tris = _triangulate(lists.astype(np.int64))
    else:
        sizes = np.array([len(f) for f in lists])
        if (sizes < 3).any():
            raise SolverError(f"{path}: face {int(np.argmax(sizes < 3))} has fewer than 3 corners")
        first_tri = np.concatenate([[0], np.cumsum(sizes - 2)])[:-1]
        tris = np.empty((int((sizes - 2).sum()), 3), dtype=np.int64)
        for n in np.unique(sizes):
            sel = np.nonzero(sizes == n)[0]
            polys = np.array([lists[i] for i in sel], dtype=np.int64)
            pos = (first_tri[sel][:, None] + np.arange(n - 2)[None, :]).ravel()
            tris[pos] = _triangulate(polys)
    if tris.min() < 0 or tris.max() >= len(verts):
        raise SolverError(f"{path}: face vertex index out of range 0..{len(verts) - 1}")
    uv = None
    for su, sv in _UV_NAMES:
        if su in vert and sv in vert:
            vuv = np.stack([np.asarray(vert[su], np.float64), np.asarray(vert[sv], np.float64)], axis=1)
            uv = vuv[tris]
            break
    return verts, tris, uv


# ---------------------------------------------------------------------------------------------
# public readers / writers


@dataclass(frozen=True)
class MeshFileReport(CleanReport):
    """A CleanReport plus what reading the file found: STL facets whose stored normal points against
    their winding (`flipped_normals`, the first few 1-based facet numbers in `flipped_examples`),
    how many corners were welded into how many vertices, and other notes."""

    flipped_normals: int = 0
    checked_normals: int = 0
    flipped_examples: tuple = ()
    welded_corners: int = 0
    welded_vertices: int = 0
    notes: tuple = ()

    @property
    def changed(self) -> bool:
        return super().changed or bool(self.flipped_normals or self.notes)

    def __str__(self) -> str:
        parts = [CleanReport.__str__(self)] if super().changed else []
        if self.flipped_normals:
            shown = ", ".join(str(i) for i in self.flipped_examples)
            more = ", ..." if self.flipped_normals > len(self.flipped_examples) else ""
            parts.append(f"{self.flipped_normals} of {self.checked_normals} facets have a stored "
                         f"normal opposite to their winding (facet {shown}{more}); the winding is "
                         f"used (for an emitter, --flip-normals reverses every facet)")
        parts.extend(self.notes)
        return "; ".join(parts) if parts else "mesh clean"


def weld_vertices(points: np.ndarray, rel_tol: float = WELD_REL) -> tuple[np.ndarray, np.ndarray]:
    """Merge points closer than about rel_tol x the bounding-box diagonal: (vertices, index) with
    points ~ vertices[index]. Each merged vertex keeps the coordinates of its first point.

    Exact copies are merged first (np.unique). The distinct points are then binned on grids of cell
    2 tol shifted by 0 or tol along each axis (8 grids): two points less than tol apart on every
    axis share a cell of at least one grid. Each point takes the smallest file index in its cells,
    repeated until nothing changes (chains of close points merge)."""
    p = np.asarray(points, dtype=np.float64)
    labels = np.arange(len(p))
    fidx = np.flatnonzero(np.isfinite(p).all(axis=1))  # non-finite points stay alone
    if len(fidx):
        uniq, first, inv = np.unique(p[fidx], axis=0, return_index=True, return_inverse=True)
        sub = _weld_distinct(uniq, first, rel_tol)
        labels[fidx] = fidx[sub[inv.reshape(-1)]]
    keep, index = np.unique(labels, return_inverse=True)
    return p[keep], index.reshape(-1)


def _weld_distinct(pts: np.ndarray, labels: np.ndarray, rel_tol: float) -> np.ndarray:
    """The smallest label among the points chained to each point by distances below the tolerance."""
    lo = pts.min(axis=0)
    tol = rel_tol * float(np.linalg.norm(pts.max(axis=0) - lo))
    if len(pts) < 2 or tol == 0:
        return labels
    scaled = (pts - lo) / (2 * tol)  # <= 1 / (2 rel_tol) + 1 cells per axis
    side = int(np.ceil(scaled.max())) + 2
    keys = []
    for sh in ([i, j, k] for i in (0, 0.5) for j in (0, 0.5) for k in (0, 0.5)):
        cell = np.floor(scaled + sh).astype(np.int64)
        if side ** 3 < 2 ** 62:
            keys.append((cell[:, 0] * side + cell[:, 1]) * side + cell[:, 2])
        else:  # a very small rel_tol: keys would overflow int64
            keys.append(np.unique(cell, axis=0, return_inverse=True)[1].reshape(-1))
    while True:
        before = labels
        for key in keys:
            labels = _group_min(key, labels)
        if np.array_equal(before, labels):
            return labels


def _group_min(key: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Each element's label replaced by the smallest label among the elements with its key."""
    order = np.lexsort((labels, key))
    ks = key[order]
    start = np.concatenate([[True], ks[1:] != ks[:-1]])
    group = np.cumsum(start) - 1
    out = np.empty_like(labels)
    out[order] = labels[order][start][group]
    return out


def _check_normals(corners: np.ndarray, stored: np.ndarray):
    """(facets checked, flipped count, first flipped 1-based facet numbers): stored normals of zero
    length and facets without area are not checked."""
    winding = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    with np.errstate(invalid="ignore", over="ignore"):
        dot = np.einsum("ij,ij->i", winding, stored)
        ok = (np.linalg.norm(stored, axis=1) > 0) & (np.linalg.norm(winding, axis=1) > 0) & np.isfinite(dot)
    flipped = np.flatnonzero(ok & (dot < 0))
    return int(ok.sum()), len(flipped), tuple(int(i) + 1 for i in flipped[:5])


def _read_soup(path, data: bytes, suffix: str):
    """STL or 3DS: welded vertices, triangles, uv, and the extra report fields."""
    extra = {}
    if suffix == ".stl":
        corners, stored, notes = read_stl(path, data)
        checked, n_flip, examples = _check_normals(corners, stored)
        extra.update(flipped_normals=n_flip, checked_normals=checked, flipped_examples=examples)
        points, uv = corners.reshape(-1, 3), None
        tri_of_points = np.arange(len(points)).reshape(-1, 3)
    else:
        points, tri_of_points, uv, notes = read_3ds(path, data)
    verts, index = weld_vertices(points)
    extra.update(welded_corners=len(points), welded_vertices=len(verts), notes=tuple(notes))
    return verts, index[tri_of_points], uv, extra


def check_coordinates(path, xyz: np.ndarray, lineno=None) -> np.ndarray:
    """xyz (metres) unless a finite coordinate exceeds COORDINATE_MAX_M (core/constants.py): then
    one SolverError naming the file (and the line, given each row's line numbers). Non-finite
    coordinates are left to the callers (a mesh drops their triangles, a points file refuses)."""
    with np.errstate(invalid="ignore"):
        big = np.isfinite(xyz) & (np.abs(xyz) > COORDINATE_MAX_M)
    if big.any():
        row = int(np.argmax(big.any(axis=1)))
        where = f"line {lineno[row]}: " if lineno is not None else ""
        raise SolverError(f"{path}: {where}coordinate {xyz[row][big[row]][0]:g} m is beyond "
                          f"{COORDINATE_MAX_M:g} m, the range the solver computes with")
    return xyz


def read_mesh_report(path, unit: str = "m") -> tuple[Mesh, CleanReport]:
    """Read an OBJ, PLY, STL or 3DS mesh (lengths in `unit`, converted to metres), validated and
    cleaned by mesh_from_arrays; returns the mesh and the report of what was removed (for STL and
    3DS a MeshFileReport, which also tells welding, flipped stored normals and notes)."""
    scale = unit_scale(unit)
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise SolverError(f"{path}: unsupported mesh format {suffix or '(none)'!r}; use .obj, .ply, "
                          f".stl or .3ds")
    data = read_bytes(path)
    extra = None
    if suffix == ".obj":
        verts, tris, uv = _read_obj(path, decode(data))
    elif suffix == ".ply":
        verts, tris, uv = _read_ply(path, data)
    else:
        verts, tris, uv, extra = _read_soup(path, data, suffix)
    mesh, report = mesh_from_arrays(check_coordinates(path, np.asarray(verts, np.float64) * scale), tris, uv,
                                    name=Path(path).name)
    if extra is not None:
        report = MeshFileReport(**asdict(report), **extra)
    return mesh, report


def read_mesh(path, unit: str = "m") -> Mesh:
    """Read an OBJ, PLY, STL or 3DS triangle mesh in metres (see read_mesh_report)."""
    return read_mesh_report(path, unit)[0]


def format_rows(fmt_row: str, arr: np.ndarray) -> str:
    """Format every row of a 2-D array with one %-format (a single C-level formatting call)."""
    if len(arr) == 0:
        return ""
    return (fmt_row * len(arr)) % tuple(arr.ravel().tolist())


def write_obj(path, mesh: Mesh, decimals: int = 6) -> None:
    """Write a Mesh as OBJ (vertices in metres with `decimals` decimals; 'vt' per distinct corner
    UV and 'f v/vt' faces when mesh.uv is set, plain 'f v' faces otherwise)."""
    d = int(decimals)
    parts = [f"# {mesh.name}: {len(mesh.vertices)} vertices, {len(mesh.triangles)} triangles, metres\n",
             f"o {mesh.name}\n" if mesh.name else "",
             format_rows(f"v %.{d}f %.{d}f %.{d}f\n", mesh.vertices)]
    tris = mesh.triangles + 1
    if mesh.uv is not None:
        uv_r = np.round(mesh.uv.reshape(-1, 2), d)
        uniq, inv = np.unique(uv_r, axis=0, return_inverse=True)
        inv = inv.reshape(-1, 3) + 1
        parts.append(format_rows(f"vt %.{d}f %.{d}f\n", uniq))
        parts.append(format_rows("f %d/%d %d/%d %d/%d\n", np.stack([tris, inv], -1).reshape(-1, 6)))
    else:
        parts.append(format_rows("f %d %d %d\n", tris))
    _write_text(path, "".join(parts))


def _stderr_warning(msg: str) -> None:
    print(f"warning: {msg}", file=sys.stderr, flush=True)


def _points_header(path, head_no: int, head: str):
    """From the header: the delimiter, the column of each of x y z nx ny nz, the other columns and
    the names of those that have one."""
    delim = next((d for d in POINTS_DELIMITERS if d in head), ",")
    names = [h.strip().strip('"').strip() for h in head.split(delim)]
    lower = [h.lower() for h in names]
    missing = [n for n in POINTS_HEADER if n not in lower]
    twice = sorted({n for n in lower if n in POINTS_HEADER and lower.count(n) > 1})
    if missing or twice:
        why = (f"no column {', '.join(missing)}" if missing else f"column {', '.join(twice)} given twice")
        raise SolverError(f"{path}: line {head_no}: header must name the columns "
                          f"{','.join(POINTS_HEADER)} (any order or case, separated by ',' or ';'): "
                          f"{why} in {head.strip()!r}")
    cols = [lower.index(n) for n in POINTS_HEADER]
    extra = [i for i in range(len(names)) if i not in cols]
    return delim, cols, extra, [names[i] for i in extra if names[i]]  # unnamed: a trailing separator


def read_points_csv(path, unit: str = "m", warn=None) -> tuple[np.ndarray, np.ndarray]:
    """Receiver points from a CSV: a header naming x, y, z, nx, ny, nz (any order, any case; other
    columns are ignored and named in a warning through `warn`, default: a `warning:` line on
    stderr), then one point per row, in file order. Separators: ',' or, as spreadsheets in
    decimal-comma locales save them, ';' (or a tab) with decimal commas ('-0,5') or points.
    Positions are converted from `unit` to metres; normals are normalised. Raises SolverError naming
    the file and line for a wrong header, a row with the wrong number of columns or a non-number,
    NaN/inf values and zero-length normals. Blank lines are skipped."""
    scale = unit_scale(unit)
    text = decode(read_bytes(path))
    numbered = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    head_no, head = numbered[0]
    delim, cols, extra, extra_names = _points_header(path, head_no, head)
    rows = numbered[1:]
    if not rows:
        raise SolverError(f"{path}: no points after the header")
    width = len(cols) + len(extra)
    split = [ln.split(delim) for _, ln in rows]
    for (n, _), cells in zip(rows, split):
        if len(cells) != width:
            raise SolverError(f"{path}: line {n}: expected {width} values (as the header has), got "
                              f"{len(cells)}")
    cells = [c.strip().strip('"') for r in split for c in (r[i] for i in cols)]
    if delim != ",":
        cells = [c.replace(",", ".") for c in cells]
    odd = strict_number_tokens(cells)
    if odd is not None:
        bad = cells.index(odd)
        raise SolverError(f"{path}: line {rows[bad // 6][0]}: {odd!r} is not a number")
    try:
        arr = np.array(cells, dtype=np.float64).reshape(-1, 6)
    except ValueError:
        bad = next(i for i, c in enumerate(cells) if not _is_float(c))
        raise SolverError(f"{path}: line {rows[bad // 6][0]}: {split[bad // 6][cols[bad % 6]].strip()!r} "
                          f"is not a number") from None
    if extra_names:
        (warn or _stderr_warning)(f"{path}: columns ignored: {', '.join(extra_names)}")
    lineno = np.array([n for n, _ in rows])
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise SolverError(f"{path}: line {lineno[np.argmax(bad)]}: NaN or infinite value")
    length = np.linalg.norm(arr[:, 3:], axis=1)
    zero = length <= 1e-12
    if zero.any():
        raise SolverError(f"{path}: line {lineno[np.argmax(zero)]}: zero-length normal")
    return check_coordinates(path, arr[:, :3] * scale, lineno), arr[:, 3:] / length[:, None]


def result_csv_text(points, normals, values) -> str:
    """The text write_result_csv writes: header 'x,y,z,nx,ny,nz,E', coordinates and normals with
    10 significant digits, E with 15."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if not (len(p) == len(n) == len(v)):
        raise SolverError(f"result: {len(p)} points, {len(n)} normals and {len(v)} values differ")
    body = format_rows("%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.15g\n", np.column_stack([p, n, v]))
    return RESULT_HEADER + "\n" + body


def write_result_csv(path, points, normals, values) -> None:
    """Write receivers and their irradiance E as CSV (see result_csv_text), atomically."""
    _write_text(path, result_csv_text(points, normals, values))


def write_text_atomic(path, text: str) -> None:
    """Write a text file atomically (used for JSON summaries)."""
    _write_text(path, text)

