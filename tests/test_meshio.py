"""Mesh / point file reading and writing."""
import os
from pathlib import Path

import numpy as np
import pytest

from solver.core.errors import SolverError
from solver.core.lamps import desk, spiral_cfl
from solver.core.mesh import Mesh, is_closed
from solver.formats.meshio import (atomic_write, read_mesh, read_mesh_report, read_points_csv, result_csv_text,
                           write_obj, write_result_csv)


def listing(folder):
    return sorted(os.listdir(folder))


# ---------------------------------------------------------------------------------------------
# OBJ


def test_obj_round_trip_lamp(tmp_path):
    mesh = spiral_cfl(segments_around=6, segments_per_turn=12)
    write_obj(tmp_path / "lamp.obj", mesh)
    back = read_mesh(tmp_path / "lamp.obj")
    assert np.array_equal(back.triangles, mesh.triangles)
    assert np.abs(back.vertices - mesh.vertices).max() <= 5e-7 + 1e-12  # 6 decimals in metres
    assert back.uv is None
    assert is_closed(back)
    assert listing(tmp_path) == ["lamp.obj"]  # no temporary left


def test_obj_round_trip_uvs(tmp_path):
    mesh = desk(1.0, 0.6, -0.5, quads=(3, 2))
    write_obj(tmp_path / "desk.obj", mesh)
    text = (tmp_path / "desk.obj").read_text()
    assert text.count("\nvt ") == 12  # one per distinct corner UV (4 x 3 grid)
    back = read_mesh(tmp_path / "desk.obj")
    assert np.array_equal(back.triangles, mesh.triangles)
    assert np.allclose(back.uv, mesh.uv, atol=5e-7)
    assert np.allclose(back.vertices, mesh.vertices, atol=5e-7)


OBJ_POLYGONS = """# polygons, negative indices, v/vt/vn forms, continuation, ignored records
mtllib x.mtl
o thing
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
g quad
s off
usemtl m
f 1/1/1 2/2/1 3/3/1 4/4/1
v 2 0 0 1.0
v 3 0 0
v 3 1 0
v 2.5 2 0
v 2 1 0
vt 0.5 0.5
f -5/-1 -4/-1 -3/-1 \\
  -2/-1 -1/-1
f 1/1 3/3 5/5
l 1 2
"""


def test_obj_polygons_negative_indices_and_uvs(tmp_path):
    (tmp_path / "p.obj").write_text(OBJ_POLYGONS)
    mesh = read_mesh(tmp_path / "p.obj")
    # quad (1 2 3 4) -> (1 2 3), (1 3 4); pentagon (5..9) -> (5 6 7), (5 7 8), (5 8 9); triangle
    expected = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8], [0, 2, 4]])
    assert np.array_equal(mesh.triangles, expected)
    assert mesh.vertices[4].tolist() == [2.0, 0.0, 0.0]  # the w component is ignored
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    exp_uv = uv[[[0, 1, 2], [0, 2, 3], [4, 4, 4], [4, 4, 4], [4, 4, 4], [0, 2, 4]]]
    assert np.array_equal(mesh.uv, exp_uv)


def test_obj_without_vt_on_every_face_has_no_uv(tmp_path):
    (tmp_path / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\n"
                                    "f 1/1 2/2 3/3\nf 1//1 2//1 4//1\n")
    mesh = read_mesh(tmp_path / "a.obj")
    assert mesh.uv is None and len(mesh.triangles) == 2


@pytest.mark.parametrize("unit,scale", [("m", 1.0), ("cm", 0.01), ("mm", 0.001)])
def test_units(tmp_path, unit, scale):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 100 0 0\nv 0 250 0\nf 1 2 3\n")
    mesh = read_mesh(tmp_path / "t.obj", unit=unit)
    assert np.allclose(mesh.vertices, np.array([[0, 0, 0], [100, 0, 0], [0, 250, 0]]) * scale, rtol=1e-15)


def test_clean_report(tmp_path):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 2 2\nv nan 0 0\n"
                                    "f 1 2 3\nf 1 2 5\nf 1 1 2\n")
    mesh, report = read_mesh_report(tmp_path / "t.obj")
    assert len(mesh.triangles) == 1 and len(mesh.vertices) == 3
    assert (report.nonfinite_triangles, report.degenerate_triangles, report.unreferenced_vertices) == (1, 1, 2)


@pytest.mark.parametrize("name,content,fragment", [
    ("missing.obj", None, "not found"),
    ("empty.obj", "", "empty"),
    ("blank.obj", "\n  \n# only a comment\n", "no vertices"),
    ("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "out of range"),
    ("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n", "out of range"),
    ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "out of range"),
    ("word.obj", "v 0 0 x\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "not a number"),
    ("short.obj", "v 0 0\n", "x y z"),
    ("line.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n", "at least 3"),
    ("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "non-zero area"),
    ("mesh.fbx", "Kaydara FBX Binary\n", "unsupported"),
])
def test_bad_obj_files(tmp_path, name, content, fragment):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    with pytest.raises(SolverError) as info:
        read_mesh(path)
    prefix, _, message = str(info.value).partition(name)
    assert message and fragment in message  # the message names the file, then the problem
    assert "\n" not in str(info.value)


def test_folder_and_unit_errors(tmp_path):
    (tmp_path / "dir.obj").mkdir()
    with pytest.raises(SolverError, match="folder"):
        read_mesh(tmp_path / "dir.obj")
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SolverError, match="unit"):
        read_mesh(tmp_path / "t.obj", unit="inch")


# ---------------------------------------------------------------------------------------------
# PLY

SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0]], dtype=np.float64)
ST = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])


def test_ply_ascii_with_uv_and_quads(tmp_path):
    text = ("ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 5\n"
            "property float x\nproperty float y\nproperty float z\nproperty float s\nproperty float t\n"
            "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
            + "".join(f"{x} {y} {z} {s} {t}\n" for (x, y, z), (s, t) in zip(SQUARE, ST))
            + "4 0 1 2 3\n3 1 4 2\n")
    (tmp_path / "a.ply").write_text(text)
    mesh = read_mesh(tmp_path / "a.ply")
    tris = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    assert np.array_equal(mesh.triangles, tris)
    assert np.array_equal(mesh.vertices, SQUARE)
    assert np.array_equal(mesh.uv, ST[tris])


def test_ply_ascii_all_triangles_fast_path(tmp_path):
    text = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
            "element face 2\nproperty list uchar uint vertex_index\nend_header\n"
            "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n")
    (tmp_path / "a.ply").write_text(text)
    mesh = read_mesh(tmp_path / "a.ply", unit="mm")
    assert np.array_equal(mesh.triangles, [[0, 1, 2], [0, 2, 3]])
    assert mesh.vertices[2].tolist() == [0.001, 0.001, 0.0]
    assert mesh.uv is None


def _binary_ply(endian, faces, vertex_uv=("u", "v"), extra_element=True):
    e = "<" if endian == "little" else ">"
    header = (f"ply\nformat binary_{endian}_endian 1.0\nelement vertex {len(SQUARE)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"property float {vertex_uv[0]}\nproperty float {vertex_uv[1]}\nproperty uchar red\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nproperty uchar flags\n"
              + ("element edge 1\nproperty int vertex1\nproperty int vertex2\n" if extra_element else "")
              + "end_header\n")
    vdt = np.dtype([("x", e + "f4"), ("y", e + "f4"), ("z", e + "f4"), ("u", e + "f4"), ("v", e + "f4"),
                    ("red", "u1")])
    vert = np.zeros(len(SQUARE), vdt)
    vert["x"], vert["y"], vert["z"] = SQUARE.T
    vert["u"], vert["v"] = ST.T
    body = vert.tobytes()
    for f in faces:
        body += np.uint8(len(f)).tobytes() + np.array(f, dtype=e + "i4").tobytes() + np.uint8(7).tobytes()
    if extra_element:
        body += np.array([0, 1], dtype=e + "i4").tobytes()
    return header.encode() + body


@pytest.mark.parametrize("endian", ["little", "big"])
@pytest.mark.parametrize("faces,tris", [
    ([[0, 1, 2], [0, 2, 3], [1, 4, 2]], [[0, 1, 2], [0, 2, 3], [1, 4, 2]]),  # all triangles: vectorised
    ([[0, 1, 2, 3], [1, 4, 2]], [[0, 1, 2], [0, 2, 3], [1, 4, 2]]),  # mixed sizes: row walk
])
def test_ply_binary(tmp_path, endian, faces, tris):
    (tmp_path / "b.ply").write_bytes(_binary_ply(endian, faces))
    mesh = read_mesh(tmp_path / "b.ply")
    assert np.array_equal(mesh.triangles, tris)
    assert np.array_equal(mesh.vertices, SQUARE.astype(np.float32).astype(np.float64))
    assert np.array_equal(mesh.uv, ST[np.array(tris)])


@pytest.mark.parametrize("data,fragment", [
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n" + b"\0" * 20,
     "truncated"),
    (b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n", "x, y, z"),
    (b"ply\nformat weird 1.0\nend_header\n", "format"),
    (b"not a ply\n", "not a PLY"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
     b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n",
     "out of range"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
     b"end_header\n0 0 0\n1 0 0\n0 1 0\n", "no faces"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty fancy x\nend_header\n", "type"),
])
def test_bad_ply(tmp_path, data, fragment):
    (tmp_path / "bad.ply").write_bytes(data)
    with pytest.raises(SolverError) as info:
        read_mesh(tmp_path / "bad.ply")
    prefix, _, message = str(info.value).partition("bad.ply")
    assert message and fragment in message


# ---------------------------------------------------------------------------------------------
# points CSV


def test_points_csv(tmp_path):
    (tmp_path / "p.csv").write_text("x, y, z, nx, ny, nz\n0,0,0,0,0,2\n\n1.5,-2,3e-1,3,4,0\n")
    pts, nrm = read_points_csv(tmp_path / "p.csv")
    assert np.array_equal(pts, [[0, 0, 0], [1.5, -2, 0.3]])
    assert np.allclose(nrm, [[0, 0, 1], [0.6, 0.8, 0]], rtol=0, atol=1e-16)
    pts_mm, nrm_mm = read_points_csv(tmp_path / "p.csv", unit="mm")
    assert np.allclose(pts_mm, pts * 0.001) and np.array_equal(nrm_mm, nrm)


def test_points_csv_single_row(tmp_path):
    (tmp_path / "p.csv").write_text("x,y,z,nx,ny,nz\n1,2,3,0,0,1")
    pts, nrm = read_points_csv(tmp_path / "p.csv")
    assert pts.shape == (1, 3) and nrm.tolist() == [[0, 0, 1]]


@pytest.mark.parametrize("text,fragment", [
    ("x,y,z,nx,ny\n0,0,0,0,0\n", "line 1: header"),
    ("x,y,z,nx,ny,NX\n0,0,0,0,0,1\n", "line 1: header"),
    ("x;y;z;nx;ny\n0;0;0;0;0\n", "no column nz"),
    ("x;y;z;nx;ny;nz\n0;0;0;0;0;1\n0;0;0;0,5;0\n", "line 3: expected 6 values"),
    ("x;y;z;nx;ny;nz\n0;0;1.234,5;0;0;1\n", "line 2: '1.234,5' is not a number"),
    ("x;y;z;nx;ny;nz\n0,0;0,0;0,0;0,0;0,0;0,0\n", "line 2: zero-length normal"),
    ("x,y,z,nx,ny,nz\n0,5;0;0;0;0;1\n", "line 2: expected 6 values"),  # ';' rows under a ',' header
    ("0,0,0,0,0,1\n", "line 1: header"),
    ("x,y,z,nx,ny,nz\n", "no points"),
    ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n0,0,0,0,1\n", "line 3: expected 6 values"),
    ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n\n0,0,0,0,1,1,1\n", "line 4: expected 6 values"),
    ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n0,a,0,0,0,1\n", "line 3: 'a' is not a number"),
    ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n0,nan,0,0,0,1\n", "line 3: NaN"),
    ("x,y,z,nx,ny,nz\n0,0,inf,0,0,1\n", "line 2: NaN or infinite"),
    ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n1,1,1,0,0,0\n", "line 3: zero-length normal"),
])
def test_bad_points_csv(tmp_path, text, fragment):
    (tmp_path / "pts.csv").write_text(text)
    with pytest.raises(SolverError) as info:
        read_points_csv(tmp_path / "pts.csv")
    prefix, _, message = str(info.value).partition("pts.csv")
    assert message and fragment in message


# The same points as a spreadsheet saves them in a decimal-point and a decimal-comma locale.
LOCALE_POINTS = np.array([[-0.5, 0.25, 0.0, 0.0, 0.0, 1.0], [0.125, -1.5, 0.03, 0.6, 0.0, 0.8],
                          [2.0, 0.1, -0.75, 0.0, -1.0, 0.0], [-0.3333333333, 7.5e-3, 1.0, 1.0, 1.0, 1.0]])


def _sheet(delim, decimal, order=(0, 1, 2, 3, 4, 5), names=("x", "y", "z", "nx", "ny", "nz"), extra=(),
           rows=LOCALE_POINTS):
    head = delim.join([names[i] for i in order] + [e for e, _ in extra])
    body = "".join(delim.join([repr(float(r[i])).replace(".", decimal) for i in order] + [v for _, v in extra])
                   + "\r\n" for r in rows)
    return "\ufeff" + head + "\r\n" + body


def test_points_csv_both_locales_identical(tmp_path):
    (tmp_path / "en.csv").write_text(_sheet(",", "."), encoding="utf-8")
    (tmp_path / "de.csv").write_text(_sheet(";", ","), encoding="utf-8")
    (tmp_path / "tab.csv").write_text(_sheet("\t", ","), encoding="utf-8")
    (tmp_path / "semi_point.csv").write_text(_sheet(";", "."), encoding="utf-8")
    en = read_points_csv(tmp_path / "en.csv")
    for other in ("de.csv", "tab.csv", "semi_point.csv"):
        got = read_points_csv(tmp_path / other)
        assert np.array_equal(got[0], en[0]) and np.array_equal(got[1], en[1])
    assert np.array_equal(en[0], LOCALE_POINTS[:, :3])  # repr round-trips exactly


def test_points_csv_header_any_order_and_case_extra_columns(tmp_path):
    order = (5, 1, 3, 0, 2, 4)
    names = ("X", "Y", "z", "Nx", "nY", "NZ")
    text = _sheet(";", ",", order=order, names=names, extra=[("Name", "lamp A"), ("E [lx]", "12,5")])
    (tmp_path / "p.csv").write_text(text, encoding="utf-8")
    warnings = []
    pts, nrm = read_points_csv(tmp_path / "p.csv", warn=warnings.append)
    ref = read_points_csv_ref()
    assert np.array_equal(pts, ref[0]) and np.array_equal(nrm, ref[1])
    assert len(warnings) == 1 and warnings[0].endswith("columns ignored: Name, E [lx]")
    assert '"' not in warnings[0] and str(tmp_path / "p.csv") in warnings[0]


def read_points_csv_ref():
    p = LOCALE_POINTS
    return p[:, :3], p[:, 3:] / np.linalg.norm(p[:, 3:], axis=1)[:, None]


def test_points_csv_trailing_separators(tmp_path):
    (tmp_path / "t.csv").write_text("x;y;z;nx;ny;nz;\n1;2;3;0;0;1;\n")
    warnings = []
    pts, _ = read_points_csv(tmp_path / "t.csv", warn=warnings.append)
    assert pts.tolist() == [[1.0, 2.0, 3.0]] and warnings == []  # an unnamed empty column: no warning


def test_points_csv_quoted_cells(tmp_path):
    (tmp_path / "q.csv").write_text('"x";"y";"z";"nx";"ny";"nz"\n"0,5";"1";"2";"0";"0";"1"\n')
    pts, _ = read_points_csv(tmp_path / "q.csv")
    assert pts.tolist() == [[0.5, 1.0, 2.0]]


@pytest.mark.slow
def test_points_csv_locales_cli_same_result_in_input_order(tmp_path):
    """Through the command: both locales give byte-identical results, rows in the input's order, and
    extra columns give one warning line."""
    import subprocess
    import sys
    root = Path(__file__).absolute().parent.parent
    v = np.array([[-0.2, -0.15, 0.5], [0.2, -0.15, 0.5], [0.2, 0.15, 0.5], [-0.2, 0.15, 0.5]])
    write_obj(tmp_path / "lamp.obj", Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), None, "sq"), decimals=9)
    rows = LOCALE_POINTS[[2, 0, 3, 1]] * [1, 1, 0, 1, 1, 1]  # receivers below the lamp, not sorted
    rows[:, 3:] = [0.0, 0.3, 1.0]
    (tmp_path / "en.csv").write_text(_sheet(",", ".", rows=rows))
    (tmp_path / "de.csv").write_text(_sheet(";", ",", order=(3, 4, 5, 2, 1, 0), names=("X", "Y", "Z", "NX", "NY", "NZ"),
                                            extra=[("id", "7")], rows=rows))
    env = dict(os.environ, PYTHONPATH=str(root))
    out = {}
    for name in ("en", "de"):
        proc = subprocess.run([sys.executable, "-m", "solver", "irradiance", "--emitter", "lamp.obj",
                               "--exitance-w-m2", "1", "--receivers", f"{name}.csv", "--method", "analytic",
                               "--workers", "1", "--quiet", "--out", f"{name}_out.csv"],
                              capture_output=True, text=True, cwd=tmp_path, env=env)
        assert proc.returncode == 0, proc.stderr
        out[name] = ((tmp_path / f"{name}_out.csv").read_text(), proc.stderr)
    assert out["en"][0] == out["de"][0]
    assert out["en"][1] == "" and out["de"][1] == "warning: de.csv: columns ignored: id\n"
    res = np.loadtxt(out["en"][0].splitlines()[1:], delimiter=",")
    np.testing.assert_allclose(res[:, :3], rows[:, :3], rtol=1e-9, atol=1e-12)  # input order kept
    assert (res[:, 6] > 0).all()


def test_points_csv_missing_and_empty(tmp_path):
    with pytest.raises(SolverError, match="not found"):
        read_points_csv(tmp_path / "none.csv")
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(SolverError, match="empty"):
        read_points_csv(tmp_path / "e.csv")


# ---------------------------------------------------------------------------------------------
# result CSV and atomic writes


def test_result_csv(tmp_path):
    pts = np.array([[0.1, -0.2, 0.3], [1.0, 2.0, 3.0]])
    nrm = np.array([[0, 0, 1.0], [0.6, 0.8, 0]])
    e = np.array([123.456789012345678, 1e-300])
    write_result_csv(tmp_path / "r.csv", pts, nrm, e)
    text = (tmp_path / "r.csv").read_text()
    assert text.splitlines()[0] == "x,y,z,nx,ny,nz,E"
    assert text.splitlines()[1] == "0.1,-0.2,0.3,0,0,1,123.456789012346"
    back = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    assert np.allclose(back[:, 6], e, rtol=1e-14, atol=0)
    assert np.array_equal(back[:, :6], np.column_stack([pts, nrm]))
    with pytest.raises(SolverError):
        result_csv_text(pts, nrm, e[:1])


def test_atomic_write_success_and_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as tmp:
            assert os.path.dirname(tmp) == str(tmp_path) and tmp.endswith(".txt")
            with open(tmp, "w") as f:
                f.write("half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert listing(tmp_path) == ["out.txt"]
    with atomic_write(target) as tmp:
        with open(tmp, "w") as f:
            f.write("new")
        assert target.read_text() == "old"  # not replaced before success
    assert target.read_text() == "new" and listing(tmp_path) == ["out.txt"]


def test_atomic_write_missing_folder(tmp_path):
    with pytest.raises(SolverError, match="does not exist"):
        write_result_csv(tmp_path / "no" / "r.csv", np.zeros((1, 3)), np.ones((1, 3)), np.ones(1))
