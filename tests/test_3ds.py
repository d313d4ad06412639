"""3DS input, checked against lib3ds 1.3 (Debian's lib3ds-1-3, the library the seed paper's program
read its .3ds lamp with), driven through ctypes: lib3ds writes the files, and lib3ds reads them back
as the reference for what their vertices are. tools/install_test_libs.sh installs the library; the
tests are skipped, saying why, where it cannot be loaded.

Tolerances: lib3ds stores float32 and the reader must give exactly those values (no transform for
a positive frame). A lamp within 0.1 m of the origin moves by <= 2^-24 * 0.1 = 6e-9 m per coordinate
in float32; the OBJ reference (write_obj, 9 decimals) by <= 5e-10 m: vertices agree within 7e-9 m,
and the irradiance within 2 * 7e-9 / 4.5e-3 (relative area change of the 4.5 mm tube) = 3e-6:
rtol 1e-5. For mirrored objects lib3ds computes the un-mirroring T S T^-1 in float32
(the matrix entries are ~1, the coordinates <= 0.3 m): its result differs from this reader's float64
one by a few float32 steps, <= 1e-6 m is ample and 1000 times smaller than any wrong reading.
"""
import ctypes as C
import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver import compute_irradiance
from solver.core.errors import SolverError
from solver.formats.meshio import read_mesh, read_mesh_report, write_obj
from solver.core.lamps import spiral_cfl
from solver.core.mesh import Mesh, is_closed, orientation

ROOT = Path(__file__).absolute().parent.parent


# ---------------------------------------------------------------------------------------------
# lib3ds 1.3 through ctypes (struct layouts from Debian's lib3ds-dev 1.3.0 headers, lib3ds/mesh.h;
# only the leading fields used here are declared, the library allocates the structs)


class _Point(C.Structure):
    _fields_ = [("pos", C.c_float * 3)]


class _Face(C.Structure):
    _fields_ = [("user", C.c_void_p), ("material", C.c_char * 64), ("points", C.c_uint16 * 3),
                ("flags", C.c_uint16), ("smoothing", C.c_uint32), ("normal", C.c_float * 3)]


class _Mesh(C.Structure):
    _fields_ = [("user", C.c_void_p), ("next", C.c_void_p), ("name", C.c_char * 64),
                ("object_flags", C.c_uint32), ("color", C.c_uint8), ("matrix", (C.c_float * 4) * 4),
                ("points", C.c_uint32), ("pointL", C.POINTER(_Point)), ("flags", C.c_uint32),
                ("flagL", C.c_void_p), ("texels", C.c_uint32), ("texelL", C.POINTER(C.c_float * 2)),
                ("faces", C.c_uint32), ("faceL", C.POINTER(_Face))]


def _load_lib3ds():
    for name in ("lib3ds-1.so.3", ctypes.util.find_library("3ds-1"), ctypes.util.find_library("3ds")):
        if not name:
            continue
        try:
            lib = C.CDLL(name)
            lib.lib3ds_mesh_new  # 1.x API (2.0 has lib3ds_file_open instead of lib3ds_file_load)
            lib.lib3ds_file_load
        except (OSError, AttributeError):
            continue
        lib.lib3ds_mesh_new.restype, lib.lib3ds_mesh_new.argtypes = C.POINTER(_Mesh), [C.c_char_p]
        for fn in ("lib3ds_mesh_new_point_list", "lib3ds_mesh_new_face_list", "lib3ds_mesh_new_texel_list"):
            getattr(lib, fn).argtypes = [C.POINTER(_Mesh), C.c_uint32]
        lib.lib3ds_file_new.restype = C.c_void_p
        lib.lib3ds_file_load.restype, lib.lib3ds_file_load.argtypes = C.c_void_p, [C.c_char_p]
        lib.lib3ds_file_save.argtypes = [C.c_void_p, C.c_char_p]
        lib.lib3ds_file_insert_mesh.argtypes = [C.c_void_p, C.POINTER(_Mesh)]
        lib.lib3ds_file_free.argtypes = [C.c_void_p]
        lib.lib3ds_file_mesh_by_name.restype = C.POINTER(_Mesh)
        lib.lib3ds_file_mesh_by_name.argtypes = [C.c_void_p, C.c_char_p]
        return lib
    return None


LIB = _load_lib3ds()
needs_lib3ds = pytest.mark.skipif(LIB is None, reason="lib3ds 1.3 (Debian package lib3ds-1-3) cannot be "
                                "loaded; tools/install_test_libs.sh installs it")


def lib3ds_write(path, objects):
    """objects: [(name, vertices (V, 3), triangles (T, 3), matrix (4, 3) rows X Y Z origin or None,
    uv (V, 2) or None)] written by lib3ds_file_save."""
    f = LIB.lib3ds_file_new()
    try:
        for name, verts, tris, matrix, uv in objects:
            m = LIB.lib3ds_mesh_new(name.encode())
            mc = m.contents
            assert mc.name == name.encode()  # the struct layout matches the library's
            assert LIB.lib3ds_mesh_new_point_list(m, len(verts)) and mc.points == len(verts)
            for i, p in enumerate(np.asarray(verts, np.float32)):
                mc.pointL[i].pos[:] = p.tolist()
            assert LIB.lib3ds_mesh_new_face_list(m, len(tris)) and mc.faces == len(tris)
            for j, t in enumerate(np.asarray(tris)):
                mc.faceL[j].points[:] = [int(k) for k in t]
            if uv is not None:
                assert LIB.lib3ds_mesh_new_texel_list(m, len(uv))
                for i, q in enumerate(np.asarray(uv, np.float32)):
                    mc.texelL[i][:] = q.tolist()
            if matrix is not None:
                for i in range(4):
                    mc.matrix[i][:3] = np.asarray(matrix[i], np.float32).tolist()
            LIB.lib3ds_file_insert_mesh(f, m)
        assert LIB.lib3ds_file_save(f, str(path).encode()), "lib3ds_file_save failed"
    finally:
        LIB.lib3ds_file_free(f)


def lib3ds_read(path, name):
    """The vertices (V, 3) float32 and triangles (T, 3) lib3ds_file_load gives for one object."""
    f = LIB.lib3ds_file_load(str(path).encode())
    assert f, f"lib3ds could not load {path}"
    try:
        m = LIB.lib3ds_file_mesh_by_name(f, name.encode()).contents
        verts = np.array([list(m.pointL[i].pos) for i in range(m.points)], np.float64)
        tris = np.array([list(m.faceL[j].points) for j in range(m.faces)], np.int64)
    finally:
        LIB.lib3ds_file_free(f)
    return verts, tris


def halves(mesh: Mesh):
    """The mesh split into two objects, each with its own vertex list (as a 3ds file stores them)."""
    out = []
    for k, sel in enumerate(np.array_split(np.arange(len(mesh.triangles)), 2)):
        used, local = np.unique(mesh.triangles[sel], return_inverse=True)
        out.append((f"half{k}", mesh.vertices[used], local.reshape(-1, 3), None, None))
    return out


POINTS = np.array([[0.0, 0.0, -0.3], [0.15, 0.05, -0.3], [-0.2, 0.1, -0.25], [0.0, 0.3, 0.0]])
NORMALS = -POINTS / np.linalg.norm(POINTS, axis=1)[:, None]  # facing the lamp at the origin


def irradiance(mesh):
    return np.asarray(compute_irradiance(mesh, POINTS, NORMALS, exitance_w_m2=1.0, method="analytic").irradiance)


# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lamp():
    return spiral_cfl(segments_around=8, segments_per_turn=16)


@needs_lib3ds
def test_lib3ds_lamp_in_two_objects_equals_obj(lamp, tmp_path):
    lib3ds_write(tmp_path / "lamp.3ds", halves(lamp))
    write_obj(tmp_path / "lamp.obj", lamp, decimals=9)
    mesh, report = read_mesh_report(tmp_path / "lamp.3ds")
    obj = read_mesh(tmp_path / "lamp.obj")
    assert len(mesh.triangles) == len(lamp.triangles)
    assert len(mesh.vertices) == len(lamp.vertices)  # the two objects' shared rim vertices welded
    assert np.array_equal(mesh.corners, lamp.corners.astype(np.float32))  # file order, float32 values
    assert is_closed(mesh) and orientation(mesh) == "outward" and not report.changed
    np.testing.assert_allclose(irradiance(mesh), irradiance(obj), rtol=1e-5, atol=0)
    for name, verts, tris, _, _ in halves(lamp):  # lib3ds reads back what it wrote
        v, t = lib3ds_read(tmp_path / "lamp.3ds", name)
        assert np.array_equal(t, tris) and np.array_equal(v, verts.astype(np.float32))


@needs_lib3ds
def test_mesh_matrix_is_the_local_frame_not_applied(tmp_path):
    """Vertices are stored in world space; a (rotated, moved) local frame does not move them."""
    verts = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float) + [0.2, -0.1, 0.3]
    tris = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    c, s = np.cos(0.7), np.sin(0.7)
    matrix = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1], [0.2, -0.1, 0.3]])  # det +1
    lib3ds_write(tmp_path / "t.3ds", [("tet", verts, tris, matrix, None)])
    mesh = read_mesh(tmp_path / "t.3ds")
    ref, _ = lib3ds_read(tmp_path / "t.3ds", "tet")
    assert np.array_equal(mesh.vertices, ref)
    assert np.abs(mesh.vertices - verts).max() <= 3e-8 and is_closed(mesh)


@needs_lib3ds
def test_mirrored_object_read_as_lib3ds_reads_it(tmp_path):
    """A negative-determinant frame: lib3ds writes the vertices mirrored in the object's local YZ
    plane and mirrors them back on reading; this reader does the same."""
    verts = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float) + [0.25, 0.05, -0.1]
    tris = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    c, s = np.cos(0.4), np.sin(0.4)
    matrix = np.array([[-c, -s, 0], [-s, c, 0], [0, 0, 1], [0.3, 0.0, -0.1]])  # det -1
    lib3ds_write(tmp_path / "m.3ds", [("mirror", verts, tris, matrix, None)])
    raw = _raw_points(tmp_path / "m.3ds")
    assert np.abs(raw - verts).max() > 0.05  # the file holds the mirrored copy
    mesh, report = read_mesh_report(tmp_path / "m.3ds")
    ref, ref_tris = lib3ds_read(tmp_path / "m.3ds", "mirror")
    assert np.array_equal(mesh.triangles, ref_tris)
    assert np.abs(mesh.vertices - ref).max() <= 1e-6 and np.abs(mesh.vertices - verts).max() <= 1e-6
    assert "mirrored" in str(report)


def _raw_points(path):
    """The POINT_ARRAY of the first object, as stored (found by its chunk id, for the test only)."""
    data = Path(path).read_bytes()
    at = data.find(b"\x10\x41")
    n = int.from_bytes(data[at + 6:at + 8], "little")
    return np.frombuffer(data, "<f4", 3 * n, at + 8).reshape(n, 3).astype(np.float64)


@needs_lib3ds
def test_texture_coordinates_per_corner(tmp_path):
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * 0.5
    lib3ds_write(tmp_path / "q.3ds", [("quad", verts, tris, None, uv)])
    mesh = read_mesh(tmp_path / "q.3ds")
    assert mesh.uv is not None and np.array_equal(mesh.uv, uv[tris])


@needs_lib3ds
def test_mm_unit(lamp, tmp_path):
    scaled = Mesh(lamp.vertices * 1000.0, lamp.triangles, None, "mm")
    lib3ds_write(tmp_path / "mm.3ds", halves(scaled))
    mesh = read_mesh(tmp_path / "mm.3ds", unit="mm")
    expected = (lamp.corners * 1000.0).astype(np.float32).astype(np.float64) * 0.001
    np.testing.assert_allclose(mesh.corners, expected, rtol=1e-15, atol=0)


@pytest.mark.slow
@needs_lib3ds
def test_cli_3ds_emitter_and_truncated_file(lamp, tmp_path):
    lib3ds_write(tmp_path / "lamp.3ds", halves(lamp))
    write_obj(tmp_path / "lamp.obj", lamp, decimals=9)
    rows = "".join(",".join(f"{x:.17g}" for x in (*p, *n)) + "\n" for p, n in zip(POINTS, NORMALS))
    (tmp_path / "pts.csv").write_text("x,y,z,nx,ny,nz\n" + rows)
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def run(emitter, out):
        return subprocess.run([sys.executable, "-m", "solver", "irradiance", "--emitter", emitter,
                               "--exitance-w-m2", "1", "--receivers", "pts.csv", "--method", "analytic",
                               "--workers", "1", "--quiet", "--out", out], capture_output=True, text=True,
                              cwd=tmp_path, env=env)
    p1, p2 = run("lamp.3ds", "a.csv"), run("lamp.obj", "b.csv")
    assert p1.returncode == 0 and p2.returncode == 0 and p1.stderr == "", (p1.stderr, p2.stderr)
    a = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1)[:, 6]
    b = np.loadtxt(tmp_path / "b.csv", delimiter=",", skiprows=1)[:, 6]
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=0)
    data = (tmp_path / "lamp.3ds").read_bytes()
    (tmp_path / "cut.3ds").write_bytes(data[:len(data) // 2])
    p3 = run("cut.3ds", "c.csv")
    assert p3.returncode == 2 and not (tmp_path / "c.csv").exists()
    lines = p3.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cut.3ds: malformed 3DS file: chunk 0x4D4D")


def _chunk(cid, payload):
    return cid.to_bytes(2, "little") + (6 + len(payload)).to_bytes(4, "little") + payload


def _tri_object(name, faces=1):
    pts = _chunk(0x4110, (3).to_bytes(2, "little") + np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], "<f4").tobytes())
    fcs = _chunk(0x4120, faces.to_bytes(2, "little") + np.array([0, 1, 2, 0] * faces, "<u2").tobytes())
    return _chunk(0x4000, name + b"\0" + _chunk(0x4100, pts + fcs))


@pytest.mark.parametrize("content,fragment", [
    (b"\x3d\x3d\x06\x00\x00\x00", "not a 3DS file"),
    (_chunk(0x4D4D, _chunk(0x3D3D, b"")), "no triangle mesh"),
    (_chunk(0x4D4D, _chunk(0x3D3D, _tri_object(b"a", faces=0))), "no triangle mesh"),
    (_chunk(0x4D4D, _chunk(0x3D3D, _chunk(0x4000, b"no end")) ), "has no end"),
    (_chunk(0x4D4D, b"\x3d\x3d\xff\xff\x00\x00"), "malformed 3DS file: chunk 0x3D3D at byte 6 has length 65535"),
    (_chunk(0x4D4D, b"\x3d\x3d\x02\x00\x00\x00"), "has length 2"),
    (_chunk(0x4D4D, _chunk(0x3D3D, _chunk(0x4000, b"b\0" + _chunk(0x4100, _chunk(0x4110, b"\x05\x00")))
                           + _tri_object(b"c"))), "vertex list announces 5 entries, its chunk holds 0"),
    (_chunk(0x4D4D, _chunk(0x3D3D, _tri_object(b"d").replace(b"\x02\x00\x00\x00", b"\x09\x00\x00\x00"))),
     "face vertex index 9 out of range 0..2"),
])
def test_bad_3ds(tmp_path, content, fragment):
    (tmp_path / "bad.3ds").write_bytes(content)
    with pytest.raises(SolverError) as info:
        read_mesh(tmp_path / "bad.3ds")
    assert str(info.value).startswith(str(tmp_path / "bad.3ds")) and fragment in str(info.value)


def test_unknown_chunks_skipped(tmp_path):
    junk = _chunk(0xAFFF, b"material" * 10) + _chunk(0x1234, b"\0" * 17)
    data = _chunk(0x4D4D, _chunk(0x0002, b"\3\0\0\0") + _chunk(0x3D3D, junk + _tri_object(b"e"))
                  + _chunk(0xB000, b"\0" * 30))
    (tmp_path / "u.3ds").write_bytes(data)
    mesh = read_mesh(tmp_path / "u.3ds")
    assert mesh.triangles.tolist() == [[0, 1, 2]]


def test_bytes_after_the_main_chunk_ignored(tmp_path):
    (tmp_path / "pad.3ds").write_bytes(_chunk(0x4D4D, _chunk(0x3D3D, _tri_object(b"f"))) + b"\xff" * 9)
    assert read_mesh(tmp_path / "pad.3ds").triangles.tolist() == [[0, 1, 2]]
