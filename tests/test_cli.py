"""The command line `python -m solver ...`, run as a user would (subprocess)."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver.core.lamps import desk, spiral_cfl
from solver.core.mesh import Mesh, make_patches, mesh_from_arrays
from solver.formats.meshio import write_obj

ROOT = Path(__file__).absolute().parent.parent


def _core_works(fn) -> bool:
    """False only while the core still raises NotImplementedError; any other failure lets the
    tests run (and show it)."""
    try:
        fn()
    except NotImplementedError:
        return False
    except Exception:
        return True
    return True


def _irradiance_probe():
    from solver import compute_irradiance
    sq = mesh_from_arrays([[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1.0]], [[0, 2, 1], [0, 3, 2]])[0]
    compute_irradiance(sq, [[0, 0, 0.0]], [[0, 0, 1.0]], exitance_w_m2=1.0, method="analytic")


def _escape_probe():
    from solver import compute_escape
    compute_escape(box(), method="hemicube", resolution=8)


def box(size=0.02, flip=False):
    """A closed axis-aligned cube, outward (or inward with flip)."""
    v = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float) * size
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    t = np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])
    if flip:
        t = t[:, ::-1]
    return Mesh(v, t, None, "box")


needs_irradiance = pytest.mark.skipif(not _core_works(_irradiance_probe),
                                      reason="solver core (compute_irradiance) not implemented yet")
needs_escape = pytest.mark.skipif(not _core_works(_escape_probe),
                                  reason="solver core (compute_escape) not implemented yet")


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def run(*args, cwd=None):
    """Run `python -m solver ARGS` from the repository root; file names (anything with a dot or a
    slash that is not a number) are taken relative to the folder `cwd`."""
    args = [str(a) for a in args]
    if cwd is not None:
        args = [str(Path(cwd) / a) if not a.startswith("-") and ("." in a or "/" in a) and not _is_number(a)
                else a for a in args]
    return subprocess.run([sys.executable, "-m", "solver", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def fcorner(a, b, c):
    """Modest #10: element under one corner of an a x b rectangle at distance c; odd in a and b."""
    A, B = a / c, b / c
    return (A / np.sqrt(1 + A * A) * np.arctan(B / np.sqrt(1 + A * A))
            + B / np.sqrt(1 + B * B) * np.arctan(A / np.sqrt(1 + B * B))) / (2 * np.pi)


def rect_ff(px, py, x0, x1, y0, y1, c):
    """Element at (px, py), facing the parallel rectangle [x0,x1]x[y0,y1] at distance c
    (superposition of signed corner rectangles)."""
    return (fcorner(x1 - px, y1 - py, c) - fcorner(x0 - px, y1 - py, c)
            - fcorner(x1 - px, y0 - py, c) + fcorner(x0 - px, y0 - py, c))


def write_square_emitter(path, a=0.4, b=0.3, c=0.5, scale=1.0):
    """a x b rectangle centred over the origin at height c, facing down (-z)."""
    v = np.array([[-a / 2, -b / 2, c], [a / 2, -b / 2, c], [a / 2, b / 2, c], [-a / 2, b / 2, c]]) * scale
    write_obj(path, Mesh(v, np.array([[0, 2, 1], [0, 3, 2]]), None, "square"), decimals=9)


POINTS = np.array([[0.0, 0.0, 0.0], [0.1, 0.05, 0.0], [-0.15, 0.1, 0.0], [0.6, -0.4, 0.0], [0.2, 0.15, 0.0]])


def write_points(path, pts=POINTS, normals=None, scale=1.0):
    normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1)) if normals is None else normals
    rows = "".join(",".join(f"{x:.17g}" for x in (*p * scale, *n)) + "\n" for p, n in zip(pts, normals))
    Path(path).write_text("x,y,z,nx,ny,nz\n" + rows)


def read_result(path):
    lines = Path(path).read_text().splitlines()
    assert lines[0] == "x,y,z,nx,ny,nz,E"
    return np.loadtxt(lines[1:], delimiter=",", ndmin=2)


@pytest.fixture
def scene(tmp_path):
    write_square_emitter(tmp_path / "lamp.obj")
    write_points(tmp_path / "pts.csv")
    write_obj(tmp_path / "desk.obj", desk(1.0, 0.6, 0.0, quads=(2, 2)))
    mesh = desk(1.0, 0.6, 0.0, quads=(1, 1))
    write_obj(tmp_path / "nouv.obj", Mesh(mesh.vertices, mesh.triangles, None, "nouv"))
    write_obj(tmp_path / "inward.obj", box(flip=True))
    write_obj(tmp_path / "box.obj", box())
    (tmp_path / "empty.obj").write_text("")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    (tmp_path / "nan.csv").write_text("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n0,nan,0,0,0,1\n")
    (tmp_path / "zero.csv").write_text("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n0,0,0,0,0,0\n")
    (tmp_path / "header.csv").write_text("x,y,z\n0,0,0\n")
    (tmp_path / "cols.csv").write_text("x,y,z,nx,ny,nz\n0,0,0,0,0,1,7\n")
    (tmp_path / "dir.obj").mkdir()
    return tmp_path


# ---------------------------------------------------------------------------------------------
# bad input: exit 2, one line "error: ...", no output file


BAD = {
    "missing emitter": ["--emitter", "none.obj"],
    "emitter is a folder": ["--emitter", "dir.obj"],
    "empty emitter": ["--emitter", "empty.obj"],
    "zero-area emitter": ["--emitter", "flat.obj"],
    "emitter format": ["--emitter", "pts.csv"],
    "inward emitter": ["--emitter", "inward.obj"],
    "flip an outward emitter": ["--emitter", "box.obj", "--flip-normals"],
    "missing receivers": ["--receivers", "none.csv"],
    "receiver format": ["--receivers", "lamp.txt"],
    "NaN point": ["--receivers", "nan.csv"],
    "zero-length normal": ["--receivers", "zero.csv"],
    "points header": ["--receivers", "header.csv"],
    "points columns": ["--receivers", "cols.csv"],
    "missing occluder": ["--occluder", "none.obj"],
    "flux zero": ["--flux-lm", "0"],
    "flux negative": ["--flux-lm", "-900"],
    "flux nan": ["--flux-lm", "nan"],
    "flux inf": ["--flux-lm", "inf"],
    "flux word": ["--flux-lm", "lots"],
    "two fluxes": ["--flux-w", "5"],
    "unknown method": ["--method", "raytrace"],
    "resolution low": ["--resolution", "7"],
    "resolution high": ["--resolution", "4097"],
    "resolution word": ["--resolution", "big"],
    "unknown unit": ["--unit", "inch"],
    "workers zero": ["--workers", "0"],
    "patch size zero": ["--patch-size", "0"],
    "patch size negative": ["--receivers", "desk.obj", "--patch-size", "-0.1"],
    "exr with points": ["--exr", "map.exr", "--exr-size", "64x32"],
    "exr without uv": ["--receivers", "nouv.obj", "--exr", "map.exr", "--exr-size", "64x32"],
    "exr without size": ["--receivers", "desk.obj", "--exr", "map.exr"],
    "exr size format": ["--receivers", "desk.obj", "--exr", "map.exr", "--exr-size", "64"],
    "exr size zero": ["--receivers", "desk.obj", "--exr", "map.exr", "--exr-size", "0x10"],
    "exr suffix": ["--receivers", "desk.obj", "--exr", "map.png", "--exr-size", "64x32"],
    "exr size without exr": ["--receivers", "desk.obj", "--exr-size", "64x32"],
    "output under a file": ["--out", "pts.csv/out.csv"],
    "json under a file": ["--json", "lamp.obj/s.json"],
    "output is a folder": ["--out", "dir.obj"],
    "no folder created on failure": ["--out", "newdir/out.csv", "--flux-lm", "0"],
    "output overwrites input": ["--out", "pts.csv"],
    "output twice": ["--json", "out.csv"],
}


def _args(overrides):
    base = {"--emitter": "lamp.obj", "--flux-lm": "900", "--receivers": "pts.csv", "--out": "out.csv",
            "--workers": "1"}
    extra = []
    i = 0
    while i < len(overrides):
        key = overrides[i]
        val = overrides[i + 1] if i + 1 < len(overrides) and not overrides[i + 1].startswith("--") else None
        if key in base and val is not None:
            base[key] = val
        else:
            extra += [key] + ([val] if val is not None else [])
        i += 2 if val is not None else 1
    return ["irradiance"] + [x for kv in base.items() for x in kv] + extra


def assert_refused(proc, folder, before, fragment=None):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    if fragment:
        assert fragment in lines[0]
    assert sorted(os.listdir(folder)) == before  # nothing written, no temporary left


@pytest.mark.slow
@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_refused(scene, case):
    before = sorted(os.listdir(scene))
    proc = run(*_args(BAD[case]), cwd=scene)
    assert_refused(proc, scene, before)


@pytest.mark.slow
def test_messages_name_the_problem(scene):
    before = sorted(os.listdir(scene))
    cases = [(["--emitter", "inward.obj"], "--flip-normals"), (["--emitter", "none.obj"], "none.obj: file not found"),
             (["--receivers", "nan.csv"], "nan.csv: line 3"), (["--receivers", "zero.csv"], "zero-length normal"),
             (["--resolution", "7"], "8..4096"), (["--flux-lm", "0"], "positive"),
             (["--method", "raytrace"], "invalid choice"), (["--exr", "m.exr", "--exr-size", "4x4"], "UVs"),
             (["--emitter", "flat.obj"], "non-zero area")]
    for override, fragment in cases:
        assert_refused(run(*_args(override), cwd=scene), scene, before, fragment)


@pytest.mark.slow
def test_no_command_and_missing_flux(scene):
    before = sorted(os.listdir(scene))
    assert_refused(run(cwd=scene), scene, before, "choose a command: irradiance, escape")
    assert_refused(run("irradiance", "--emitter", "lamp.obj", "--receivers", "pts.csv", "--out", "o.csv",
                       cwd=scene), scene, before, "--flux-lm")


@pytest.mark.slow
def test_escape_bad_input(scene):
    before = sorted(os.listdir(scene))
    assert_refused(run("escape", "--emitter", "none.obj", cwd=scene), scene, before, "not found")
    assert_refused(run("escape", "--emitter", "inward.obj", cwd=scene), scene, before, "--flip-normals")
    assert_refused(run("escape", "--emitter", "box.obj", "--json", "box.obj/s.json", cwd=scene), scene, before)
    assert_refused(run("escape", "--emitter", "box.obj", "--resolution", "5000", cwd=scene), scene, before)


# ---------------------------------------------------------------------------------------------
# results


@pytest.mark.slow
@needs_irradiance
def test_closed_form_rectangle(scene):
    """E with exitance 1 is the form factor: Modest #10 by superposition, to 1e-9 relative."""
    proc = run("irradiance", "--emitter", "lamp.obj", "--exitance-w-m2", "1", "--receivers", "pts.csv",
               "--method", "analytic", "--workers", "1", "--out", "r.csv", "--json", "s.json", cwd=scene)
    assert proc.returncode == 0, proc.stderr
    res = read_result(scene / "r.csv")
    assert np.allclose(res[:, :3], POINTS) and np.allclose(res[:, 3:6], [0, 0, 1])
    exact = np.array([rect_ff(x, y, -0.2, 0.2, -0.15, 0.15, 0.5) for x, y, _ in POINTS])
    assert np.allclose(res[:, 6], exact, rtol=1e-9, atol=0)
    assert res[0, 6] == pytest.approx(4 * fcorner(0.2, 0.15, 0.5), rel=1e-9)
    doc = json.loads((scene / "s.json").read_text())
    assert doc["unit"] == "W/m2" and doc["method"] == "analytic" and doc["resolution"] is None
    assert doc["receivers"] == 5 and doc["emitter_triangles"] == 2
    assert doc["emitter_area"] == pytest.approx(0.12, rel=1e-12)
    assert doc["min"] == pytest.approx(exact.min(), rel=1e-9) and doc["max"] == pytest.approx(exact.max(), rel=1e-9)
    assert doc["mean"] == pytest.approx(exact.mean(), rel=1e-9)
    assert doc["u0"] == pytest.approx(exact.min() / exact.mean(), rel=1e-9)
    assert doc["flux_received"] is None  # points have no area
    for key in ("seconds", "decisions"):
        assert key in doc
    assert proc.stdout == ""  # with --json, nothing on stdout


@pytest.mark.slow
@needs_irradiance
def test_flux_units_and_lengths(scene):
    """--flux-w F gives F / A times the form factor in W/m2, --flux-lm lux; files in mm give the
    same numbers as files in metres."""
    write_square_emitter(scene / "lamp_mm.obj", scale=1000.0)
    write_points(scene / "pts_mm.csv", scale=1000.0)
    common = ["--receivers", "pts.csv", "--method", "analytic", "--workers", "1", "--quiet"]
    p1 = run("irradiance", "--emitter", "lamp.obj", "--flux-w", "6", *common, "--out", "new/sub/w.csv", cwd=scene)
    p2 = run("irradiance", "--emitter", "lamp.obj", "--flux-lm", "6", *common, "--out", "lm.csv", cwd=scene)
    p3 = run("irradiance", "--emitter", "lamp_mm.obj", "--flux-w", "6", "--unit", "mm",
             *[c if c != "pts.csv" else "pts_mm.csv" for c in common], "--out", "mm.csv", cwd=scene)
    for p in (p1, p2, p3):
        assert p.returncode == 0, p.stderr
        assert p.stderr == ""  # --quiet
    exact = np.array([rect_ff(x, y, -0.2, 0.2, -0.15, 0.15, 0.5) for x, y, _ in POINTS]) * 6 / 0.12
    e_w, e_lm, e_mm = (read_result(scene / f)[:, 6] for f in ("new/sub/w.csv", "lm.csv", "mm.csv"))
    assert np.allclose(e_w, exact, rtol=1e-9) and np.array_equal(e_w, e_lm)
    assert np.allclose(e_mm, e_w, rtol=1e-9)
    assert np.allclose(read_result(scene / "mm.csv")[:, :3], POINTS, rtol=1e-12, atol=1e-15)
    assert "illuminance E [lux]" in p2.stdout and "irradiance E [W/m2]" in p1.stdout
    assert "method: analytic" in p1.stdout


@pytest.mark.slow
@needs_irradiance
def test_mesh_receivers_json_and_exr(scene):
    from solver.formats.exr import read_exr
    from solver.formats.lightmap import uv_at, uv_to_texel
    proc = run("irradiance", "--emitter", "lamp.obj", "--exitance-w-m2", "1", "--receivers", "desk.obj",
               "--patch-size", "0.1", "--method", "analytic", "--workers", "1", "--out", "r.csv",
               "--json", "s.json", "--exr", "map.exr", "--exr-size", "100x60", cwd=scene)
    assert proc.returncode == 0, proc.stderr
    patches = make_patches(desk(1.0, 0.6, 0.0, quads=(2, 2)), 0.1)
    res = read_result(scene / "r.csv")
    assert len(res) == len(patches)  # rows in patch order
    assert np.allclose(res[:, :3], patches.centroids, atol=1e-9)
    assert np.allclose(res[:, 3:6], [0, 0, 1])
    # the emitter faces down at z = 0.5 over a desk at z = 0 facing up: exact per patch centroid
    exact = np.array([rect_ff(x, y, -0.2, 0.2, -0.15, 0.15, 0.5) for x, y, _ in patches.centroids])
    assert np.allclose(res[:, 6], exact, rtol=1e-9)
    doc = json.loads((scene / "s.json").read_text())
    assert doc["receivers"] == len(patches)
    assert doc["flux_received"] == pytest.approx(float((res[:, 6] * patches.areas).sum()), rel=1e-12)
    assert doc["mean"] == pytest.approx(float((res[:, 6] * patches.areas).sum() / 0.6), rel=1e-12)
    img, header = read_exr(scene / "map.exr")
    assert img.shape == (60, 100)
    rows, cols = uv_to_texel(uv_at(patches.uv), 100, 60)
    assert np.array_equal(img[rows, cols], res[:, 6].astype(np.float32))
    assert header["hemilux:unit"] == "W/m2" and header["hemilux:method"] == "analytic"
    assert header["hemilux:resolution"] == 0  # analytic: no image
    for key in ("min", "mean", "max", "u0"):
        assert header[f"hemilux:{key}"] == pytest.approx(doc[key], rel=1e-6)
    assert not [f for f in os.listdir(scene) if ".tmp" in f]


@pytest.mark.slow
@needs_irradiance
def test_human_summary_and_flip_normals(scene):
    proc = run("irradiance", "--emitter", "box.obj", "--flux-lm", "100", "--receivers", "pts.csv",
               "--method", "analytic", "--workers", "1", "--out", "a.csv", cwd=scene)
    flipped = run("irradiance", "--emitter", "inward.obj", "--flip-normals", "--flux-lm", "100", "--receivers",
                  "pts.csv", "--method", "analytic", "--workers", "1", "--out", "b.csv", cwd=scene)
    assert proc.returncode == 0 and flipped.returncode == 0, (proc.stderr, flipped.stderr)
    assert np.allclose(read_result(scene / "a.csv")[:, 6], read_result(scene / "b.csv")[:, 6], rtol=1e-12)
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("illuminance E [lux] on 5 points: min ") and "U0" in lines[0]
    assert lines[-1].startswith("method: analytic")
    assert "method: analytic" in proc.stderr  # information on stderr without --quiet


@pytest.mark.slow
@needs_irradiance
def test_cleaned_emitter_is_reported(scene):
    text = (scene / "lamp.obj").read_text() + "f 1 1 2\n"  # one zero-area triangle
    (scene / "dirty.obj").write_text(text)
    proc = run("irradiance", "--emitter", "dirty.obj", "--exitance-w-m2", "1", "--receivers", "pts.csv",
               "--method", "analytic", "--workers", "1", "--quiet", "--out", "r.csv", cwd=scene)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("warning: emitter ") and "1 zero-area triangles" in proc.stderr
    exact = rect_ff(0, 0, -0.2, 0.2, -0.15, 0.15, 0.5)
    assert read_result(scene / "r.csv")[0, 6] == pytest.approx(exact, rel=1e-9)


@pytest.fixture(scope="module")
def small_lamp(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lamp")
    write_obj(folder / "spiral.obj", spiral_cfl(segments_around=6, segments_per_turn=10))
    pts = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 6), np.linspace(-0.2, 0.2, 5)), -1).reshape(-1, 2)
    write_points(folder / "grid.csv", np.column_stack([pts, np.full(len(pts), -0.3)]))
    return folder


@pytest.mark.slow
@needs_irradiance
def test_workers_give_identical_results(small_lamp):
    args = ["irradiance", "--emitter", "spiral.obj", "--flux-lm", "900", "--receivers", "grid.csv",
            "--method", "hemicube", "--resolution", "16", "--quiet"]
    one = run(*args, "--workers", "1", "--out", "one.csv", "--json", "one.json", cwd=small_lamp)
    two = run(*args, "--workers", "2", "--out", "two.csv", "--json", "two.json", cwd=small_lamp)
    assert one.returncode == 0 and two.returncode == 0, (one.stderr, two.stderr)
    assert (small_lamp / "one.csv").read_text() == (small_lamp / "two.csv").read_text()
    j1, j2 = (json.loads((small_lamp / f).read_text()) for f in ("one.json", "two.json"))
    assert j2["workers"] == 2 and j1["workers"] == 1
    assert j1["method"] == j2["method"] == "hemicube" and j1["resolution"] == j2["resolution"] == 16
    for key in ("min", "mean", "max", "u0"):
        assert j1[key] == j2[key]
    assert j1["decisions"] == j2["decisions"]
    e = read_result(small_lamp / "one.csv")[:, 6]
    assert (e > 0).all() and j1["unit"] == "lux"


@pytest.mark.slow
@needs_escape
def test_escape_of_a_convex_box(scene):
    """A convex closed surface cannot see itself: escape fraction 1, F_self 0."""
    proc = run("escape", "--emitter", "box.obj", "--resolution", "32", "--json", "e.json", cwd=scene)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((scene / "e.json").read_text())
    assert doc["escape_fraction"] == pytest.approx(1.0, abs=1e-9)
    assert doc["self_form_factor"] == pytest.approx(0.0, abs=1e-9)
    assert doc["emitter_area"] == pytest.approx(6 * 0.02**2, rel=1e-9)
    assert {"method", "resolution", "seconds"} <= set(doc)
    assert math.isclose(doc["escape_fraction"] + doc["self_form_factor"], 1.0, abs_tol=1e-9)
    assert "escape fraction: 1.0000" in proc.stdout and "F_self: 0.0000" in proc.stdout


# ---------------------------------------------------------------------------------------------
# the API the commands call (solver/api.py)


def _stick():
    from solver.core.lamps import stick_lamp
    return stick_lamp(2, segments_per_leg=6, segments_per_bend=4, segments_around=8)


def _far_patch(nx=20):
    """A floor patch 2.8-3.6 m from the 2U stick: auto serves most of it from the lamp's own
    intensity table (tests/test_far_field.py)."""
    xs, ys = np.linspace(2.0, 3.0, nx), np.linspace(-0.5, 0.5, nx)
    x, y = np.meshgrid(xs, ys)
    pts = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, -2.0)])
    return pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))


def test_api_in_process_paths_equal_the_solvers_own():
    """workers=None is what the add-on steps and a sweep variant runs: exactly (==)
    solves.farfield.compute_irradiance_far, with the far field auto (the add-on) and off (the
    sweep, far_field None: then exactly compute_irradiance at the tolerance, decisions too).
    Independent of the API's own code.
    Whether the table pays is timed, so a first run fills the in-memory table: the two runs
    compared then find every direction rendered, and the table pays in both by a wide margin."""
    from solver import api
    from solver.solves import farfield
    lamp, (pts, nrm) = _stick(), _far_patch(30)
    rec = api.points_receivers(points_m=pts, normals=nrm)
    farfield.clear_memory_cache()
    farfield.compute_irradiance_far(lamp, pts, nrm, flux_lm=1000.0, tolerance=0.005)
    mine = api.irradiance(emitter=lamp, receivers=rec, flux_lm=1000.0, tolerance=0.005)
    ref = farfield.compute_irradiance_far(lamp, pts, nrm, flux_lm=1000.0, tolerance=0.005)
    farfield.clear_memory_cache()
    assert mine.result.decisions["far_field"].startswith("table look-up")  # the far path is exercised
    np.testing.assert_array_equal(mine.values, ref.irradiance)
    assert mine.workers == 1 and mine.stats["mean"] == ref.irradiance.mean()
    off = api.irradiance(emitter=lamp, receivers=rec, flux_lm=1000.0, tolerance=0.005, far_field="off",
                         far_field_note="not in a sweep")
    plain = compute_irradiance_ref(lamp, pts, nrm)
    np.testing.assert_array_equal(off.values, plain.irradiance)
    assert off.result.decisions["far_field"] == "not used: not in a sweep"
    none = api.irradiance(emitter=lamp, receivers=rec, flux_lm=1000.0, tolerance=0.005, far_field=None)
    np.testing.assert_array_equal(none.values, plain.irradiance)
    assert jsonable_eq(none.result.decisions, plain.decisions)  # a sweep variant's record, as before


def compute_irradiance_ref(lamp, pts, nrm):
    from solver import compute_irradiance
    return compute_irradiance(lamp, pts, nrm, flux_lm=1000.0, tolerance=0.005)


def test_api_workers_resolve_once_and_agree(tmp_path):
    """workers=N resolves the settings once: 1 and 2 processes give identical numbers (==) and the
    same decisions, and equal compute_irradiance run with those resolved settings (an independent
    call of the solver, not the API's pool)."""
    from solver import api, compute_irradiance
    from solver.solves import farfield
    lamp = _stick()
    pts, nrm = _far_patch(8)
    pts = pts + [-2.4, 0.0, 1.5]  # near the lamp: no far field, every receiver computed
    rec = api.points_receivers(points_m=pts, normals=nrm)
    runs = [api.irradiance(emitter=lamp, receivers=rec, flux_w=5.0, workers=w, cache_dir=None) for w in (1, 2)]
    assert [r.workers for r in runs] == [1, 2]
    np.testing.assert_array_equal(runs[0].values, runs[1].values)
    assert jsonable_eq(runs[0].result.decisions, runs[1].result.decisions)
    r = runs[0].result
    assert r.decisions["far_field"].startswith("not used")
    lod = r.decisions.get("emitter_lod") or {}
    ref = compute_irradiance(lamp, pts, nrm, flux_w=5.0, method=r.method, resolution=r.resolution,
                             near_resolution=r.decisions.get("hemicube_resolution"),
                             error_estimate=r.error_estimate,
                             emitter_lod=lod.get("cell_m") if lod.get("used") else False)
    np.testing.assert_array_equal(runs[0].values, ref.irradiance)
    farfield.clear_memory_cache()


def jsonable_eq(a, b):
    from solver.api import jsonable
    return jsonable(a) == jsonable(b)


def test_api_steps_cancel_ends_the_worker_processes():
    """drive(api.irradiance_steps(..., workers=2), progress) with a progress that says stop at the
    first receivers done: Cancelled, and no worker process is left (the pool was terminated when
    the generator was closed)."""
    import multiprocessing as mp
    from solver import api
    from solver.core.errors import Cancelled
    from solver.core.steps import drive
    lamp = _stick()
    pts, nrm = _far_patch(30)
    pts = pts + [-2.4, 0.0, 1.5]
    seen = []

    def progress(stage, done, total):
        seen.append(stage)
        return not (stage == "irradiance" and done > 0)
    gen = api.irradiance_steps(emitter=lamp, receivers=api.points_receivers(points_m=pts, normals=nrm),
                               flux_w=5.0, method="hemicube", resolution=64, workers=2, far_field="off")
    with pytest.raises(Cancelled):
        drive(gen, progress)
    assert "irradiance" in seen and not mp.active_children()


def test_api_files_all_or_nothing(tmp_path):
    """write_files: when one writer fails, no file of the set appears (not even those written
    before it), no temporary is left, the folder it created is removed again, and the error is one
    SolverError line naming the file (not its temporary)."""
    from solver import api
    from solver.core.errors import SolverError

    def broken(tmp):
        raise OSError("disk full")
    files = {tmp_path / "a.txt": api.text_writer("a\n"), tmp_path / "sub" / "b.txt": broken}
    with pytest.raises(SolverError, match=r"sub/b\.txt: cannot write \(disk full\)$"):
        api.write_files(files)
    assert not (tmp_path / "a.txt").exists()
    assert list(tmp_path.rglob("*")) == []
    api.write_files({tmp_path / "a.txt": api.text_writer("a\n")})
    assert (tmp_path / "a.txt").read_text() == "a\n"


def test_api_irradiance_files_are_the_commands(small_lamp):
    """The irradiance command's CSV and JSON are exactly what api.irradiance_files writes for
    api.irradiance on the same inputs (JSON: all but the timings)."""
    from solver import api
    from solver.formats.meshio import read_mesh, read_points_csv
    args = ["irradiance", "--emitter", "spiral.obj", "--flux-lm", "900", "--receivers", "grid.csv",
            "--workers", "1", "--quiet", "--out", "cmd.csv", "--json", "cmd.json"]
    assert run(*args, cwd=small_lamp).returncode == 0
    pts, nrm = read_points_csv(small_lamp / "grid.csv")
    r = api.irradiance(emitter=read_mesh(small_lamp / "spiral.obj"),
                       receivers=api.points_receivers(points_m=pts, normals=nrm), flux_lm=900.0, workers=1,
                       cache_dir=None)
    cmd = json.loads((small_lamp / "cmd.json").read_text())
    api.write_files(api.irradiance_files(r, csv_path=small_lamp / "api.csv", json_path=small_lamp / "api.json",
                                         inputs=cmd["inputs"]))
    assert (small_lamp / "api.csv").read_bytes() == (small_lamp / "cmd.csv").read_bytes()
    mine = json.loads((small_lamp / "api.json").read_text())
    for doc in (mine, cmd):
        for k in ("seconds", "solver_seconds"):
            doc.pop(k)
        cost = doc["decisions"].get("far_field_cost") or {}
        for k in [k for k in cost if k.startswith("s_per_") or k.endswith("_s")]:
            cost.pop(k)
    assert mine == cmd
