"""STL input, checked against files written by two independent programs: Blender's own exporter
(bpy.ops.wm.stl_export, in a subprocess of the bpy module) and trimesh (test environment only).

Each writer also writes an OBJ of the same mesh; the STL must give the same mesh and the same
irradiance as that OBJ, to the rounding of the two files. Tolerances:
- Blender's OBJ writes 6 decimals (metres): a vertex moves by <= 5e-7 m; STL stores float32, a
  vertex at |x| < 0.5 m moves by <= 2^-25 * 0.5 = 1.5e-8 m. Vertices agree within 5.2e-7 m.
- irradiance from a uniform exitance: moving the emitter's vertices by d changes its area by a
  relative 2 d / r at most (r = tube radius, 0.05 m here: 2.1e-5) and the form factor to a
  receiver 0.2 m or more away by about 3 d / 0.2 (1e-5): rtol 1e-4 with a margin of 3. Dropping or
  flipping one of the tube's 96 triangles changes E by ~1 %.
- trimesh's OBJ writes 8 significant decimals (<= 5e-9 m) and the lamp (solver.core.lamps.spiral_cfl)
  lies within 0.06 m (float32 <= 2e-9 m): vertices within 1e-8 m; the 4.5 mm tube radius then
  bounds the irradiance change by 2 * 1e-8 / 4.5e-3 = 4.4e-6: rtol 2e-5.
"""
import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from solver import compute_irradiance
from solver.core.errors import SolverError
from solver.formats.meshio import WELD_REL, read_mesh, read_mesh_report, weld_vertices
from solver.core.lamps import spiral_cfl
from solver.core.mesh import is_closed, orientation

ROOT = Path(__file__).absolute().parent.parent
HAVE_BPY = importlib.util.find_spec("bpy") is not None

# receivers around the tube below (axis along x through (0, 0, 0.3)), facing it
POINTS = np.array([[0.0, 0.0, 0.0], [0.2, 0.1, 0.0], [-0.3, 0.05, 0.05], [0.0, 0.35, 0.3], [0.1, -0.3, 0.5]])


def _normals_to(points, target):
    d = np.asarray(target) - points
    return d / np.linalg.norm(d, axis=1)[:, None]


NORMALS = _normals_to(POINTS, [0.0, 0.0, 0.3])

BLENDER_SCRIPT = textwrap.dedent("""
    import sys, bpy
    out = sys.argv[1]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    def tube(name, fill):
        bpy.ops.mesh.primitive_cylinder_add(vertices=16, radius=0.05, depth=0.3, end_fill_type=fill,
                                            location=(0.0, 0.0, 0.3), rotation=(0.0, 1.5707963267948966, 0.0))
        ob = bpy.context.active_object
        ob.name = name
        return ob
    capped, open_ = tube("capped", "NGON"), tube("open", "NOTHING")
    def only(ob):
        for o in bpy.context.scene.objects:
            o.select_set(o is ob)
        bpy.context.view_layer.objects.active = ob
    axes = dict(forward_axis="Y", up_axis="Z")
    only(capped)
    bpy.ops.wm.stl_export(filepath=out + "/tube.stl", export_selected_objects=True, **axes)
    bpy.ops.wm.stl_export(filepath=out + "/tube_ascii.stl", ascii_format=True, export_selected_objects=True, **axes)
    bpy.ops.wm.stl_export(filepath=out + "/tube_mm.stl", global_scale=1000.0, export_selected_objects=True, **axes)
    bpy.ops.wm.obj_export(filepath=out + "/tube.obj", export_selected_objects=True, export_uv=False,
                          export_normals=False, export_materials=False, export_triangulated_mesh=True, **axes)
    only(open_)
    bpy.ops.wm.stl_export(filepath=out + "/open.stl", export_selected_objects=True, **axes)
""")


@pytest.fixture(scope="module")
def blender(tmp_path_factory):
    """Folder with Blender-written tube.stl (binary), tube_ascii.stl, tube_mm.stl (x1000), tube.obj
    (the same capped 16-sided tube, r 0.05 m, length 0.3 m) and open.stl (without caps)."""
    if not HAVE_BPY:
        pytest.skip("bpy (Blender as a Python module) is not installed: no Blender-written STL to test")
    out = tmp_path_factory.mktemp("blender_stl")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(out / "user"))
    proc = subprocess.run([sys.executable, "-c", BLENDER_SCRIPT, str(out)], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


@pytest.fixture(scope="module")
def trimesh_files(tmp_path_factory):
    """lamp.stl (binary), lamp_ascii.stl and lamp.obj written by trimesh from one spiral CFL mesh."""
    trimesh = pytest.importorskip("trimesh", reason="trimesh (the second STL writer) is not installed")
    out = tmp_path_factory.mktemp("trimesh_stl")
    lamp = spiral_cfl(segments_around=8, segments_per_turn=16)
    tm = trimesh.Trimesh(lamp.vertices, lamp.triangles, process=False)
    tm.export(out / "lamp.stl")
    (out / "lamp_ascii.stl").write_text(trimesh.exchange.stl.export_stl_ascii(tm))
    (out / "lamp.obj").write_text(trimesh.exchange.obj.export_obj(tm, include_normals=False,
                                                                  include_texture=False))
    return out


def irradiance(mesh, points=POINTS, normals=NORMALS):
    res = compute_irradiance(mesh, points, normals, exitance_w_m2=1.0, method="analytic")
    return np.asarray(res.irradiance)


def nearest_distance(a, b):
    """For each point of a, the distance to the nearest point of b."""
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min(axis=1)


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "solver", *args], capture_output=True, text=True, cwd=cwd,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


def write_points(path, points, normals, scale=1.0):
    rows = "".join(",".join(f"{x:.17g}" for x in (*p * scale, *n)) + "\n" for p, n in zip(points, normals))
    Path(path).write_text("x,y,z,nx,ny,nz\n" + rows)


# ---------------------------------------------------------------------------------------------
# Blender's exporter


@pytest.mark.parametrize("name", ["tube.stl", "tube_ascii.stl"])
def test_blender_stl_equals_obj(blender, name):
    stl, report = read_mesh_report(blender / name)
    obj = read_mesh(blender / "tube.obj")
    assert len(stl.triangles) == len(obj.triangles) == 4 * 16 - 4  # 16 quads -> 32, two 16-gons -> 28
    assert len(stl.vertices) == len(obj.vertices) == 32  # welded back to the indexed mesh
    assert nearest_distance(stl.vertices, obj.vertices).max() <= 5.2e-7
    assert report.flipped_normals == 0 and report.checked_normals == len(stl.triangles)
    assert not report.changed
    e_stl, e_obj = irradiance(stl), irradiance(obj)
    assert (e_obj > 0).all()
    np.testing.assert_allclose(e_stl, e_obj, rtol=1e-4, atol=0)


def test_blender_capped_tube_closed_open_tube_not(blender):
    capped = read_mesh(blender / "tube.stl")
    assert is_closed(capped) and orientation(capped) == "outward"
    assert not is_closed(read_mesh(blender / "open.stl"))


@pytest.mark.slow
def test_blender_mm_units_cli(blender, tmp_path):
    """STL in millimetres with --unit mm (points in mm too) = the OBJ in metres."""
    write_points(tmp_path / "pts_mm.csv", POINTS, NORMALS, scale=1000.0)
    write_points(tmp_path / "pts.csv", POINTS, NORMALS)
    common = ["--exitance-w-m2", "1", "--method", "analytic", "--workers", "1", "--quiet"]
    p_mm = run_cli("irradiance", "--emitter", str(blender / "tube_mm.stl"), "--unit", "mm",
                   "--receivers", "pts_mm.csv", "--out", "mm.csv", *common, cwd=tmp_path)
    p_m = run_cli("irradiance", "--emitter", str(blender / "tube.obj"), "--receivers", "pts.csv",
                  "--out", "m.csv", *common, cwd=tmp_path)
    assert p_mm.returncode == 0 and p_m.returncode == 0, (p_mm.stderr, p_m.stderr)
    assert p_mm.stderr == ""  # a clean STL warns about nothing
    e_mm = np.loadtxt(tmp_path / "mm.csv", delimiter=",", skiprows=1)[:, 6]
    e_m = np.loadtxt(tmp_path / "m.csv", delimiter=",", skiprows=1)[:, 6]
    np.testing.assert_allclose(e_mm, e_m, rtol=1e-4, atol=0)
    assert 0.34 < read_mesh(blender / "tube_mm.stl", unit="mm").vertices.max() < 0.36  # in metres


def _facet_normal_offset(k):
    return 84 + 50 * k  # the stored normal is the first 12 bytes of facet k (0-based)


def test_flipped_facet_normal_reported(blender, tmp_path):
    data = bytearray((blender / "tube.stl").read_bytes())
    at = _facet_normal_offset(4)
    data[at:at + 12] = (-np.frombuffer(bytes(data[at:at + 12]), "<f4")).astype("<f4").tobytes()
    (tmp_path / "flip.stl").write_bytes(bytes(data))
    mesh, report = read_mesh_report(tmp_path / "flip.stl")
    assert report.flipped_normals == 1 and report.flipped_examples == (5,)
    assert "1 of 60 facets have a stored normal opposite to their winding (facet 5)" in str(report)
    assert is_closed(mesh)  # the winding is used, not the stored normal
    write_points(tmp_path / "pts.csv", POINTS, NORMALS)
    proc = run_cli("irradiance", "--emitter", "flip.stl", "--exitance-w-m2", "1", "--receivers", "pts.csv",
                   "--method", "analytic", "--workers", "1", "--quiet", "--out", "r.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("warning: emitter flip.stl: 1 of 60 facets") and proc.stderr.count("\n") == 1


def test_reversed_facet_winding_reported(blender, tmp_path):
    data = bytearray((blender / "tube.stl").read_bytes())
    at = _facet_normal_offset(9) + 12  # swap corners 2 and 3 of facet 10
    data[at + 12:at + 24], data[at + 24:at + 36] = data[at + 24:at + 36], data[at + 12:at + 24]
    (tmp_path / "rev.stl").write_bytes(bytes(data))
    mesh, report = read_mesh_report(tmp_path / "rev.stl")
    assert report.flipped_normals == 1 and report.flipped_examples == (10,)
    assert not is_closed(mesh)  # one facet now faces the other way


def test_truncated_binary_refused_exit_2(blender, tmp_path):
    data = (blender / "tube.stl").read_bytes()
    (tmp_path / "cut.stl").write_bytes(data[:-30])
    write_points(tmp_path / "pts.csv", POINTS, NORMALS)
    proc = run_cli("irradiance", "--emitter", "cut.stl", "--flux-lm", "900", "--receivers", "pts.csv",
                   "--workers", "1", "--out", "r.csv", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cut.stl: truncated binary STL"), proc.stderr
    assert "60 facets" in lines[0] and "59 whole facets" in lines[0]
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.slow
def test_blender_stl_as_receiver_mesh(blender, tmp_path):
    """--receivers takes an STL mesh (the extension check in the irradiance command)."""
    from solver.formats.meshio import write_obj
    from solver.core.lamps import desk
    trimesh = pytest.importorskip("trimesh", reason="trimesh (the second STL writer) is not installed")
    d = desk(1.0, 0.6, 0.0, quads=(2, 2))
    write_obj(tmp_path / "desk.obj", d)
    trimesh.Trimesh(d.vertices, d.triangles, process=False).export(tmp_path / "desk.stl")
    common = ["--emitter", str(blender / "tube.stl"), "--exitance-w-m2", "1", "--method", "analytic",
              "--workers", "1", "--quiet"]
    p1 = run_cli("irradiance", *common, "--receivers", "desk.stl", "--out", "a.csv", cwd=tmp_path)
    p2 = run_cli("irradiance", *common, "--receivers", "desk.obj", "--out", "b.csv", cwd=tmp_path)
    assert p1.returncode == 0 and p2.returncode == 0, (p1.stderr, p2.stderr)
    a = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "b.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)  # float32 moves the desk by <= 3e-8 m


# ---------------------------------------------------------------------------------------------
# trimesh, the second writer


@pytest.mark.parametrize("name", ["lamp.stl", "lamp_ascii.stl"])
def test_trimesh_stl_equals_obj(trimesh_files, name):
    stl, report = read_mesh_report(trimesh_files / name)
    obj = read_mesh(trimesh_files / "lamp.obj")
    assert len(stl.triangles) == len(obj.triangles) and len(stl.vertices) == len(obj.vertices)
    assert nearest_distance(stl.vertices, obj.vertices).max() <= 1e-8
    assert is_closed(stl) and orientation(stl) == "outward" and not report.changed
    np.testing.assert_allclose(irradiance(stl), irradiance(obj), rtol=2e-5, atol=0)


# ---------------------------------------------------------------------------------------------
# detection by content, bad files (no writer needed)


def _binary_stl(corners, normals=None, header=b"", extra=b""):
    corners = np.asarray(corners, np.float32).reshape(-1, 3, 3)
    normals = np.zeros((len(corners), 3), np.float32) if normals is None else np.asarray(normals, np.float32)
    rec = np.zeros(len(corners), np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["n"], rec["v"] = normals, corners
    return header.ljust(80, b" ")[:80] + np.uint32(len(corners)).tobytes() + rec.tobytes() + extra


TETRA = np.array([[[0, 0, 0], [0, 1, 0], [1, 0, 0]], [[0, 0, 0], [0, 0, 1], [0, 1, 0]],
                  [[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]]], float)


def test_binary_with_solid_header_is_binary(tmp_path):
    (tmp_path / "sw.STL").write_bytes(_binary_stl(TETRA, header=b"solid part1 exported by a CAD program"))
    mesh = read_mesh(tmp_path / "sw.STL")
    assert len(mesh.vertices) == 4 and is_closed(mesh) and orientation(mesh) == "outward"


def test_ascii_keywords_any_case_names_and_several_solids(tmp_path):
    def facet(c):
        return "  FACET NORMAL 0 0 0\n   OUTER LOOP\n" + "".join(
            f"    VERTEX {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in c) + "   ENDLOOP\n  ENDFACET\n"
    text = ("solid facet vertex names\n" + "".join(facet(c) for c in TETRA[:2]) + "endsolid facet\n"
            + "SOLID second\r\n" + "".join(facet(c) for c in TETRA[2:]).replace("\n", "\r\n") + "ENDSOLID\r\n")
    (tmp_path / "a.stl").write_text(text)
    mesh, report = read_mesh_report(tmp_path / "a.stl")
    assert len(mesh.triangles) == 4 and is_closed(mesh)
    assert report.checked_normals == 0  # zero stored normals are not checked


def test_trailing_bytes_noted(tmp_path):
    (tmp_path / "t.stl").write_bytes(_binary_stl(TETRA, extra=b"\0" * 7))
    _, report = read_mesh_report(tmp_path / "t.stl")
    assert report.changed and "7 bytes after the last of the 4 facets ignored" in str(report)


@pytest.mark.parametrize("content,fragment", [
    (b"\x01\x02\x03", "not an STL file"),
    (_binary_stl(TETRA)[:84] + b"\0" * 10, "truncated binary STL: the header announces 4 facets"),
    (_binary_stl(TETRA[:0]), "no facets"),
    (b"solid x\nendsolid x\n", "no facets"),
    (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n",
     "facet 1 has 2 vertices"),
    (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 zero\n", "'zero' is not"),
    (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1", "needs 3 numbers"),
])
def test_bad_stl(tmp_path, content, fragment):
    (tmp_path / "bad.stl").write_bytes(content)
    with pytest.raises(SolverError) as info:
        read_mesh(tmp_path / "bad.stl")
    assert str(info.value).startswith(str(tmp_path / "bad.stl")) and fragment in str(info.value)


def test_degenerate_and_duplicate_facets_reported(tmp_path):
    soup = np.concatenate([TETRA, TETRA[:1], [[[0, 0, 0], [1, 0, 0], [2, 0, 0]]]])  # a copy, a sliver
    (tmp_path / "d.stl").write_bytes(_binary_stl(soup))
    mesh, report = read_mesh_report(tmp_path / "d.stl")
    assert report.degenerate_triangles == 1 and report.duplicate_triangles == 1
    assert "1 zero-area triangles" in str(report) and len(mesh.triangles) == 4 and is_closed(mesh)


def test_weld_tolerance():
    """Copies one float32 step apart weld; points 1e-4 of the diagonal apart do not."""
    base = TETRA.reshape(-1, 3)
    nudged = base + np.where(base == 0, 0.0, np.spacing(np.float32(1.0)))  # one float32 step at 1
    pts = np.concatenate([base, nudged, base + 1e-4 * np.sqrt(3)])
    verts, index = weld_vertices(pts)
    assert len(verts) == 8  # 4 corners + their 4 shifted copies
    assert np.array_equal(index[:12], index[12:24])
    assert np.array_equal(verts[index[:12]], base)  # the first copy's coordinates are kept
    assert WELD_REL == 1e-6


def test_ascii_with_nul_padding_is_ascii(tmp_path):
    text = "solid t\n" + "".join("facet normal 0 0 0\nouter loop\n" + "".join(
        f"vertex {x} {y} {z}\n" for x, y, z in c) + "endloop\nendfacet\n" for c in TETRA) + "endsolid t\n"
    (tmp_path / "pad.stl").write_bytes(text.encode() + b"\0" * 40)
    mesh, report = read_mesh_report(tmp_path / "pad.stl")
    assert len(mesh.triangles) == 4 and not report.changed
